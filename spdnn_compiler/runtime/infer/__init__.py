"""Inference: metrics, evaluation of a checkpoint or of prediction folders, prediction on images,
ONNX export, batch-norm folding and the benchmark. Depends on ``model/`` (loading, checkpoint,
device), ``data/`` and the compiler; nothing from ``train/``."""
