"""Inference: metrics, evaluation of a checkpoint or of prediction folders, prediction on images,
ONNX export, batch-norm folding and the benchmark. Depends on ``train/`` (model plan, checkpoint),
``data/`` and the compiler."""
