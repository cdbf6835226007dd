# Network 1 of the SPDNN paper (Fig. 13): fully convolutional, no pooling.
name: net1
description: fully convolutional network without pooling (paper Fig. 13)
input: {channels: 1, height: 80, width: 264}
defaults: {filters: 16, pool: max, unpool: repeat}
layers:
  - 3C
  - 3C
  - 3C
  - 3C
  - 3C        # un-pooled back to full size
  - 3C
  - 3C
output: {label: 3C, filters: 1, activation: sigmoid, batch_norm: false}
