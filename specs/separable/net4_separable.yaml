# The paper's network 4 (Fig. 16) with depthwise-separable convs (kD: a k×k depthwise conv, then a
# 1×1 pointwise one, batch norm, activation) where it works on the 8× pooled data: 8,625
# parameters against network 4's 14,337. Merged with network 4 it shares the 3C layers at
# distances 1 and 5-7 and the output, not the separable ones, whose labels differ (17,937
# parameters merged against 22,962 separate).
name: net4_separable
description: network 4 with depthwise-separable convs on the 8x pooled data
input: {channels: 1, height: 80, width: 264}
defaults: {filters: 16, pool: max, unpool: repeat}
layers:
  - 3C
  - 3D8P
  - 3D8P
  - 3D8P
  - 3C        # un-pooled back to full size
  - 3C
  - 3C
output: {label: 3C, filters: 1, activation: sigmoid, batch_norm: false}
