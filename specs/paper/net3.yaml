# Network 3 of the SPDNN paper (Fig. 15): fully convolutional, data pooled by 4 in layers 2-4.
name: net3
description: fully convolutional network with 4x4 pooling (paper Fig. 15)
input: {channels: 1, height: 80, width: 264}
defaults: {filters: 16, pool: max, unpool: repeat}
layers:
  - 3C
  - 3C4P
  - 3C4P
  - 3C4P
  - 3C        # un-pooled back to full size
  - 3C
  - 3C
output: {label: 3C, filters: 1, activation: sigmoid, batch_norm: false}
