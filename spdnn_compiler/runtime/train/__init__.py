"""Training: the recipe as code, the losses, the trainer (single process or DDP under torchrun),
the run folder's files, and warm starts from trained parts (inherit). Depends on ``model/``
(plan, checkpoint, settings), ``data/`` and the compiler only."""
