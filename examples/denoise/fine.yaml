# Fine detail: full-resolution 3x3 convs with a skip connection (a DAG spec).
name: fine
description: full-resolution detail path with a residual-style skip
input: {channels: 1, height: 64, width: 64}
defaults: {filters: 12}
layers:
  - {label: 3C, id: c1}
  - {label: 3C, id: c2}
  - {label: 3C, id: c3}
  - {label: 3C, id: c4, from: [c3, c1]}   # concatenates c3 and c1
output: {label: 3C, filters: 1, activation: sigmoid, batch_norm: false}
