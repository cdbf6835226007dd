# A small study for `make demo`: the paper's four experiments, a few epochs, one seed.
name: demo
specs: [../specs/paper/net1.yaml, ../specs/paper/net2.yaml, ../specs/paper/net3.yaml,
        ../specs/paper/net4.yaml, ../specs/paper/net5.yaml, ../specs/paper/net6.yaml,
        ../specs/paper/net7.yaml, ../specs/paper/net8.yaml]
train: {epochs: 4, batch_size: 8}   # the default recipe (docs/training.md)
seeds: [0]
runs:
  - {name: exp1, label: Exp. 1, input: gray+seg, target: post}
  - {name: exp2, label: Exp. 2, input: gray, target: post}
  - {name: exp3, label: Exp. 3, input: gray+seg, target: raw}
  - {name: exp4, label: Exp. 4, input: gray, target: raw}
ablation: {run: exp2}   # used with --ablation only (make demo does not pass it)
examples: 3
