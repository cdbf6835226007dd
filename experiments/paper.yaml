# The paper's study (Section 2.3): four experiments on one seeded split, ten seeds of every
# arm (the seed is the unit of replication: docs/study.md), and the ablation of the merged
# model against its eight parts (each part epoch-matched, the best part on validation also
# compute-matched, their voting, one network matched to SPDNN in parameters and FLOPs, and the
# warm start, all with the same seeds). The gray+seg experiments see a segmentation model's
# labels (seg: predicted), as the paper's saw SegNet's; Exp. 1x feeds the renderer's exact
# labels, the upper bound. `make paper` runs it on 2,000 synthetic scenes (1,400 train), the
# segmenter trained on 200 others (--seg-data); pass --data for your own folder (a KITTI stereo
# folder with `spdnnc data targets` run on it). At most 30 epochs, early-stopped by the
# convergence rule. An estimate of ~30 h on 2 AVX2 cores in fp32 (docs/study.md, "The cost of
# make paper"); the committed results/paper was made by the earlier 3-seed, 300-scene file.
name: paper
specs: [../specs/paper/net1.yaml, ../specs/paper/net2.yaml, ../specs/paper/net3.yaml,
        ../specs/paper/net4.yaml, ../specs/paper/net5.yaml, ../specs/paper/net6.yaml,
        ../specs/paper/net7.yaml, ../specs/paper/net8.yaml]
train: {epochs: 30, batch_size: 8, patience: 3}   # the default recipe (docs/training.md),
                                                  # early-stopped when converged
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
seg: predicted
segmenter: {spec: ../specs/seg/segmenter.yaml, epochs: 30}
runs:
  - {name: exp1, label: Exp. 1, input: gray+seg, target: post}
  - {name: exp2, label: Exp. 2, input: gray, target: post}
  - {name: exp3, label: Exp. 3, input: gray+seg, target: raw}
  - {name: exp4, label: Exp. 4, input: gray, target: raw}
  - {name: exp1x, label: Exp. 1 (exact labels), input: gray+seg, target: post, seg: exact}
ablation:
  run: exp2
  wide: ../specs/matched/single.yaml    # + one network matched to SPDNN in parameters and
                                        # FLOPs (each within 1 %), on every seed
  compute_matched: {schedule: plateau, parts: best}  # + the best part (on validation) given
                                        # SPDNN's training FLOPs, every seed, the lr annealed on
                                        # plateaus within the budget
examples: 3
# The pre-registered family, each claim once (docs/study.md): verdicts use Holm-adjusted p
# within it; a claim whose minimum detectable effect (80 % power) exceeds `effect` dB (or, for
# mono vs stereo, the 0.5 dB margin) and is not established reads "underpowered".
claims:
  effect: 0.5
  family: [merged-vs-best-part, merged-vs-best-part-compute, merged-vs-matched,
           merged-vs-voting, post-vs-raw-gray+seg, post-vs-raw-gray, seg-exact-post,
           seg-predicted-post, seg-predicted-raw, mono-vs-stereo, warm-vs-scratch]
