# Global context: pooled by 8, a 16-unit dense bottleneck, viewed back as 12 x 8 x 8.
name: context
description: global context through a dense bottleneck
input: {channels: 1, height: 64, width: 64}
defaults: {filters: 12}
layers:
  - 3C
  - 3C8P
  - 16F
  - {label: 768F, dropout: 0.2}   # 768 = 12 x 8 x 8
  - 3C8P
  - 3C
output: {label: 3C, filters: 1, activation: sigmoid, batch_norm: false}
