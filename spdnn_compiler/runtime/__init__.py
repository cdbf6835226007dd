"""The runtime, in floors that depend only downward: ``data/`` (synthesis, KITTI, LIDAR,
targets, the dataset), ``model/`` (plan, build, load, the checkpoint and init formats, device
and precision, run-folder records, shipped models), then ``train/`` (config file, trainer,
multi-seed runs, torchrun) and ``infer/`` (metrics, evaluate, predict, export, bench, engines),
neither importing the other, and ``study/`` (study file, runner, baselines, verdicts, report)
over both. This side may import torch; the compiler never imports it."""
