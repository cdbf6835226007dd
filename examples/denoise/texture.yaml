# Texture: the same first layer, then 5x5 convs on data pooled by 4 (average pooling).
name: texture
description: mid-scale texture path, average pooled by 4
input: {channels: 1, height: 64, width: 64}
defaults: {filters: 12, pool: avg, unpool: bilinear}
layers:
  - 3C
  - 5C4P
  - 5C4P
  - 3C          # back to full size (bilinear)
output: {label: 3C, filters: 1, activation: sigmoid, batch_norm: false}
