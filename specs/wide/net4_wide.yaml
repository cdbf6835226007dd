# The paper's network 4 (Fig. 16) widened to the merged SPDNN's parameter count: 84 filters a
# layer give 383,713 parameters against the merged model's 380,783 (gray input). The ablation
# trains it beside the parts, so "merged beats its parts" is also asked of one network as large.
name: net4_wide
description: network 4 with 84 filters a layer, parameter-matched to the merged SPDNN
input: {channels: 1, height: 80, width: 264}
defaults: {filters: 84, pool: max, unpool: repeat}
layers:
  - 3C
  - 3C8P
  - 3C8P
  - 3C8P
  - 3C        # un-pooled back to full size
  - 3C
  - 3C
output: {label: 3C, filters: 1, activation: sigmoid, batch_norm: false}
