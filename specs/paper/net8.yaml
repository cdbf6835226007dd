# Network 8 of the SPDNN paper (Fig. 20): net4 with dense layers on the right-hand side.
name: net8
description: 8x8 pooling, then an auto-encoder with a 30-unit bottleneck (paper Fig. 20)
input: {channels: 1, height: 80, width: 264}
defaults: {filters: 16, pool: max, unpool: repeat, dropout: 0.5}
layers:
  - 3C
  - 3C8P
  - 3C8P
  - 3C8P
  - 3C8P      # pooled to the smallest size
  - 3C8P
  - 30F       # the bottleneck
  - 5280F     # viewed as 16 x 10 x 33 by the next layer
  - 3C8P
  - 3C        # un-pooled back to full size
output: {label: 3C, filters: 1, activation: sigmoid, batch_norm: false}
