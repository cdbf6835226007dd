# Network 2 of the SPDNN paper (Fig. 14): fully convolutional, data pooled by 2 in layers 2-4.
name: net2
description: fully convolutional network with 2x2 pooling (paper Fig. 14)
input: {channels: 1, height: 80, width: 264}
defaults: {filters: 16, pool: max, unpool: repeat}
layers:
  - 3C
  - 3C2P
  - 3C2P
  - 3C2P
  - 3C        # un-pooled back to full size
  - 3C
  - 3C
output: {label: 3C, filters: 1, activation: sigmoid, batch_norm: false}
