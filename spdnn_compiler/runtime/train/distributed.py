"""One process or many: what ``torchrun`` sets up, as one small object the trainer asks.

``torchrun --nproc_per_node=N -m spdnn_compiler train ...`` sets RANK, WORLD_SIZE and
LOCAL_RANK; every rank then builds the same model from the same seed, and
DistributedDataParallel averages the gradients (gloo on CPU, NCCL on GPUs).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
from torch import nn

from ...errors import ModelError


@dataclass(frozen=True)
class Dist:
    """Rank, world size and device of this process."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0
    device: torch.device = torch.device("cpu")

    @property
    def is_main(self) -> bool:
        """Rank 0 logs and writes checkpoints."""
        return self.rank == 0

    @property
    def active(self) -> bool:
        """True under torchrun with more than one process."""
        return self.world > 1

    def wrap(self, model: nn.Module) -> nn.Module:
        """The model DistributedDataParallel-wrapped when there are several processes."""
        if not self.active:
            return model
        from torch.nn.parallel import DistributedDataParallel

        ids = [self.local_rank] if self.device.type == "cuda" else None
        return DistributedDataParallel(model, device_ids=ids)

    def barrier(self) -> None:
        """Wait for every rank (no-op alone)."""
        if self.active:
            torch.distributed.barrier()


def pick_device(name: str, local_rank: int = 0) -> torch.device:
    """``cpu``, ``cuda`` or ``auto`` (CUDA when available); one GPU per local rank."""
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda":
        if not torch.cuda.is_available():
            raise ModelError(
                "--device cuda was asked for, but no CUDA GPU is available",
                hint="use --device cpu (or auto)",
            )
        return torch.device("cuda", local_rank % torch.cuda.device_count())
    return torch.device("cpu")


def setup(device: str) -> Dist:
    """Join the process group torchrun describes in the environment, or run alone."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank, local_rank = int(os.environ.get("RANK", "0")), int(os.environ.get("LOCAL_RANK", "0"))
    dev = pick_device(device, local_rank)
    if world > 1 and not torch.distributed.is_initialized():
        if dev.type == "cuda":
            torch.cuda.set_device(dev)
        torch.distributed.init_process_group("nccl" if dev.type == "cuda" else "gloo")
    return Dist(rank, world, local_rank, dev)


def teardown(dist: Dist) -> None:
    """Leave the process group."""
    if dist.active and torch.distributed.is_initialized():
        torch.distributed.destroy_process_group()


def reduce_sum(value: torch.Tensor, dist: Dist) -> torch.Tensor:
    """The sum of ``value`` over ranks (``value`` itself alone)."""
    if not dist.active:
        return value
    total = value.clone()
    torch.distributed.all_reduce(total)
    return total
