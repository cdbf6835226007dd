"""Validation at each epoch's end, per task: depth (the training loss on the target, PSNR and
RMSE against the truth, and example images) or segmentation (cross-entropy, mIoU, pixel
accuracy). Each takes the run (:class:`Validated`: what a :class:`.trainer.Trainer` holds) and
returns its ``val_*`` scores, ``val_loss`` first."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, Protocol

import torch
from torch import nn
from tqdm import tqdm

from ..data.classes import NUM_CLASSES
from ..data.dataset import DepthDataset
from ..model.config import Precision, ResolvedSettings, TrainConfig
from . import interrupt
from . import segmentation as seg
from .batches import epoch_batches, loader, tensors
from .distributed import Dist, reduce_sum
from .losses import depth_loss
from .recipe import autocast


class Validated(Protocol):
    """What validation reads from a run (and ``examples``, which depth validation sets)."""

    model: nn.Module
    val_set: DepthDataset
    cfg: TrainConfig
    dist: Dist
    precision: Precision
    examples: torch.Tensor | None

    @property
    def settings(self) -> ResolvedSettings: ...


def _val_batches(run: Validated, batches: list[list[int]]) -> Iterator[dict[str, Any]]:
    """The validation batches behind a progress bar (on a terminal, rank 0 only)."""
    total = sum(len(b) for b in batches) * run.dist.world
    with tqdm(
        total=total,
        desc="validation",
        unit="sample",
        leave=False,
        disable=None if run.dist.is_main else True,
    ) as bar:
        for batch in loader(run.val_set, batches, 0, run.cfg, run.dist):
            interrupt.check()
            yield batch
            bar.update(len(batch["name"]) * run.dist.world)


def validate_segmentation(run: Validated) -> dict[str, float]:
    """Validation cross-entropy, mIoU and pixel accuracy."""
    dist = run.dist
    batches = epoch_batches(len(run.val_set), run.settings.batch_size, 0, 0, dist, False)
    run.model.eval()
    total = torch.zeros(2, dtype=torch.float64, device=dist.device)
    matrix = torch.zeros(NUM_CLASSES, NUM_CLASSES, dtype=torch.int64, device=dist.device)
    with torch.no_grad():
        for batch in _val_batches(run, batches):
            x, labels = seg.split_input(tensors(batch, dist.device)[0])
            with autocast(run.precision, dist.device):
                logits = run.model(x).float()
            total[0] += seg.loss(logits, labels).double() * len(x)
            total[1] += len(x)
            matrix += seg.confusion(logits, labels)
    run.model.train()
    total, matrix = reduce_sum(total, dist), reduce_sum(matrix, dist)
    scores = seg.iou(matrix.cpu())
    return {
        "val_loss": float(total[0] / total[1].clamp(min=1)),
        "val_miou": float(scores["miou"] or 0.0),
        "val_accuracy": float(scores["pixel_accuracy"] or 0.0),
    }


def validate_depth(run: Validated) -> dict[str, float]:
    """Validation loss (the training loss on the target), PSNR and RMSE against the truth."""
    dist = run.dist
    batches = epoch_batches(len(run.val_set), run.settings.batch_size, 0, 0, dist, False)
    run.model.eval()
    sums = torch.zeros(5, dtype=torch.float64, device=dist.device)
    run.examples = None
    with torch.no_grad():
        for batch in _val_batches(run, batches):
            x, target, tvalid, truth, valid = tensors(batch, dist.device)
            with autocast(run.precision, dist.device):
                pred = run.model(x)
            pred = pred.float()
            if run.examples is None:  # the first images: prediction | truth, side by side
                run.examples = torch.cat([pred[:4], truth[:4]], dim=3).cpu()
            sums[0] += depth_loss(run.settings.loss, pred, target, tvalid).double() * len(x)
            sums[1] += len(x)
            v = valid.to(pred.dtype)
            per_image = ((pred - truth) ** 2 * v).sum((1, 2, 3)) / v.sum((1, 2, 3)).clamp(1)
            per_image = per_image.double().clamp(min=1e-12)  # a perfect image: 120 dB
            sums[2] += (10 * torch.log10(1 / per_image)).sum()
            sums[3] += per_image.sqrt().sum()
            sums[4] += per_image.numel()
    run.model.train()
    total = reduce_sum(sums, dist)
    images = max(float(total[4]), 1.0)
    return {
        "val_loss": float(total[0] / total[1].clamp(min=1)),
        "val_psnr": float(total[2]) / images,
        "val_rmse": float(total[3]) / images,
    }
