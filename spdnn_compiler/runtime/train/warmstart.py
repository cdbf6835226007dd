"""Where a run's starting weights come from (``--init``): an ``init.pt`` made by ``spdnnc
inherit`` from trained parts, or a checkpoint of the same model (fine-tuning with a new recipe),
given as a path or a shipped model's name.
"""

from __future__ import annotations

import torch

from ...errors import Location, ModelError
from ..model import checkpoint
from ..model.initfile import load_init
from ..model.safefile import is_checkpoint
from ..model.shipped import checkpoint_path


def initial_weights(path: str, source_sha256: str) -> dict[str, torch.Tensor]:
    """``--init``: an ``init.pt`` from spdnnc inherit, or a checkpoint of the same model (a
    shipped model's name, e.g. ``paper-gray``, is its checkpoint)."""
    path = checkpoint_path(path)
    try:
        return load_init(path, source_sha256)
    except ModelError as not_init:
        if not is_checkpoint(path):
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
