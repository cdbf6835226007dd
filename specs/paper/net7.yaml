# Network 7 of the SPDNN paper (Fig. 19): net3 with dense layers on the right-hand side.
name: net7
description: 4x4 pooling, then an auto-encoder with a 30-unit bottleneck (paper Fig. 19)
input: {channels: 1, height: 80, width: 264}
defaults: {filters: 16, pool: max, unpool: repeat, dropout: 0.5}
layers:
  - 3C
  - 3C4P
  - 3C4P
  - 3C4P
  - 3C8P      # pooled to the smallest size
  - 3C8P
  - 30F       # the bottleneck
  - 5280F     # viewed as 16 x 10 x 33 by the next layer
  - 3C8P
  - 3C        # un-pooled back to full size
output: {label: 3C, filters: 1, activation: sigmoid, batch_norm: false}
