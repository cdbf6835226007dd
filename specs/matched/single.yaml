# One single network matched to the merged SPDNN of specs/paper/ in both parameters and FLOPs
# (the fair "one network of its size" arm of the ablation; docs/study.md). Network 5's layout
# (paper Fig. 17) with 28 filters in its four full-size layers and a 32-unit bottleneck:
# 377,953 parameters and 1,092,115,200 FLOPs per sample against the merged model's 380,783
# and 1,097,015,040 (gray input, spdnnc explain), each within 1 %. The widened network 4
# (specs/wide/) matches the parameters only, at 7.5 x the FLOPs.
name: single_matched
description: network 5 with 28 filters at full size and a 32-unit bottleneck, matched to the merged SPDNN
input: {channels: 1, height: 80, width: 264}
defaults: {filters: 28, pool: max, unpool: repeat, dropout: 0.5}
layers:
  - 3C
  - 3C
  - 3C
  - 3C
  - {label: 3C8P, filters: 16}   # pooled to the smallest size
  - {label: 3C8P, filters: 16}
  - 32F       # the bottleneck
  - 5280F     # viewed as 16 x 10 x 33 by the next layer
  - {label: 3C8P, filters: 16}
  - 3C        # un-pooled back to full size
output: {label: 3C, filters: 1, activation: sigmoid, batch_norm: false}
