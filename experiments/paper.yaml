# The paper's study (Section 2.3): four experiments on one seeded split, three seeds, and the
# ablation of the merged model against its eight parts (each part, their voting and the warm
# start with all three seeds). `make paper` runs it on synthetic scenes; pass --data for your
# own folder (a KITTI stereo folder with `spdnnc data targets` run on it) and --epochs for a
# longer schedule on a GPU.
name: paper
specs: [../specs/paper/net1.yaml, ../specs/paper/net2.yaml, ../specs/paper/net3.yaml,
        ../specs/paper/net4.yaml, ../specs/paper/net5.yaml, ../specs/paper/net6.yaml,
        ../specs/paper/net7.yaml, ../specs/paper/net8.yaml]
train: {epochs: 12, batch_size: 8, patience: 3}   # the default recipe (docs/training.md)
seeds: [0, 1, 2]
runs:
  - {name: exp1, label: Exp. 1, input: gray+seg, target: post}
  - {name: exp2, label: Exp. 2, input: gray, target: post}
  - {name: exp3, label: Exp. 3, input: gray+seg, target: raw}
  - {name: exp4, label: Exp. 4, input: gray, target: raw}
ablation: {run: exp2, wide: ../specs/wide/net4_wide.yaml}  # + one network as large as SPDNN
examples: 3
