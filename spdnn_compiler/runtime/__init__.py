"""The runtime, in wings that depend only downward: ``data/`` (synthesis, KITTI, targets, the
dataset), ``train/`` (model plan, config, checkpoint, trainer), ``infer/`` (metrics, evaluate,
predict, export, bench) and ``study/`` (study file, runner, baselines, tables, report).
This side may import torch (inside the functions that need it); the compiler never imports it."""
