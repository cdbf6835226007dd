"""The data side of a run: the training and validation sets, this rank's batches of an epoch
(whole batches made in DataLoader workers), and a batch's tensors on the device."""

from __future__ import annotations

from typing import Any

import torch
from torch.utils.data import DataLoader, Dataset

from ...errors import Location, ModelError
from ..data.camera import MAX_DEPTH
from ..data.dataset import DepthDataset
from ..data.inputs import Inputs
from ..model.config import Task, TrainConfig
from .distributed import Dist

CHANNELS_LAST = torch.channels_last


def epoch_batches(
    n: int, batch: int, seed: int, epoch: int, dist: Dist, shuffle: bool
) -> list[list[int]]:
    """This rank's batches of one epoch: a (seed, epoch) permutation split across ranks."""
    if shuffle:
        generator = torch.Generator().manual_seed(seed + epoch)
        order = torch.randperm(n, generator=generator).tolist()
        order += order[: (-n) % dist.world]  # every rank takes as many steps
    else:
        order = list(range(n))
    mine = order[dist.rank :: dist.world]
    return [mine[i : i + batch] for i in range(0, len(mine), batch)]


class _Batches(Dataset[dict[str, Any]]):
    """Whole batches of one epoch as items, so DataLoader workers make batches, not samples."""

    def __init__(self, dataset: DepthDataset, batches: list[list[int]], epoch: int) -> None:
        self.dataset, self.batches, self.epoch = dataset, batches, epoch

    def __len__(self) -> int:
        return len(self.batches)

    def __getitem__(self, index: int) -> dict[str, Any]:
        return self.dataset.batch(self.batches[index], self.epoch)


def datasets(cfg: TrainConfig, size: tuple[int, int]) -> tuple[DepthDataset, DepthDataset]:
    """Training and validation sets at the model's input size (cached unless --no-cache)."""
    s = cfg.resolved()
    inputs = Inputs.GRAY_SEG if cfg.task is Task.SEGMENTATION else cfg.input  # ids as channel 2
    common: dict[str, Any] = {
        "inputs": inputs,
        "target": cfg.target.value,
        "size": size,
        "seed": cfg.seed,
        "cache": s.cache,
    }
    train = DepthDataset(cfg.data, "train", augment=s.augment, limit=s.limit, **common)
    if not train.names:
        raise ModelError(
            "the training split is empty",
            Location(cfg.data),
            hint="make more samples: spdnnc data synth --count N",
        )
    val = DepthDataset(cfg.data, "val", **common)
    return train, val


def loader(
    dataset: DepthDataset, batches: list[list[int]], epoch: int, cfg: TrainConfig, dist: Dist
) -> DataLoader[dict[str, Any]]:
    """Batches of one epoch, made in ``cfg.workers`` processes (0: in this one)."""
    return DataLoader(
        _Batches(dataset, batches, epoch),
        batch_size=None,
        num_workers=cfg.workers,
        pin_memory=dist.device.type == "cuda",
    )


def tensors(batch: dict[str, Any], device: torch.device) -> list[torch.Tensor]:
    """input (channels-last), target, target_valid, normalised truth, truth_valid on device."""
    x = batch["input"].to(device, non_blocking=True).contiguous(memory_format=CHANNELS_LAST)
    truth = (batch["depth"] / MAX_DEPTH).clamp(0, 1)
    rest = [batch["target"], batch["target_valid"], truth, batch["valid"]]
    return [x, *(t.to(device, non_blocking=True) for t in rest)]
