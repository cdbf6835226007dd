"""Training: the model plan (which model, compiled once), the run config, the checkpoint, the
trainer (single process or DDP under torchrun), and warm starts from trained parts (inherit).
Depends on ``data/`` and the compiler only."""
