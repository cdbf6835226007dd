"""Where a run's starting weights come from (``--init``): an ``init.pt`` made by ``spdnnc
inherit`` from trained parts, or a checkpoint of the same model (fine-tuning with a new recipe).
"""

from __future__ import annotations

import torch

from ...errors import Location, ModelError


def initial_weights(path: str, source_sha256: str) -> dict[str, torch.Tensor]:
    """``--init``: an ``init.pt`` from spdnnc inherit, or a checkpoint of the same model."""
    from . import checkpoint
    from .inherit import load_init

    try:
        return load_init(path, source_sha256)
    except ModelError as not_init:
        if not checkpoint.is_checkpoint(path):
            raise
        try:
            ckpt = checkpoint.load(path)
        except ModelError:
            raise not_init from None
    if ckpt.source_sha256 != source_sha256:
        raise ModelError(
            "this checkpoint was trained for another model (its code hash differs)",
            Location(path),
            hint="--init takes a checkpoint of the same specs, or an init.pt from spdnnc inherit",
        )
    return ckpt.model
