# Network 4 of the SPDNN paper (Fig. 16): fully convolutional, data pooled by 8 in layers 2-4.
name: net4
description: fully convolutional network with 8x8 pooling (paper Fig. 16)
input: {channels: 1, height: 80, width: 264}
defaults: {filters: 16, pool: max, unpool: repeat}
layers:
  - 3C
  - 3C8P
  - 3C8P
  - 3C8P
  - 3C        # un-pooled back to full size
  - 3C
  - 3C
output: {label: 3C, filters: 1, activation: sigmoid, batch_norm: false}
