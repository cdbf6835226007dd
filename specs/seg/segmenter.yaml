# A small encoder-decoder for the 11 road-scene classes (the segmentation task): the gray
# image in, one linear logit per class out. Its predicted labels feed the gray+seg runs as
# the paper fed SegNet's. Multi-scale: full, 1/2, 1/4 and 1/8 resolution, joined at the end.
name: segmenter
input: {channels: 1, height: 80, width: 264}
defaults: {filters: 24}
layers:
  - {label: 3C, id: full}
  - {label: 3C2P, id: half}
  - {label: 3C4P, id: quarter}
  - {label: 3C8P, id: eighth}
  - {label: 3C8P, id: context}
  - {label: 3C, from: [full, {id: half, unpool: bilinear}, {id: quarter, unpool: bilinear},
                       {id: context, unpool: bilinear}]}
output: {label: 3C, filters: 11, activation: linear, batch_norm: false}
