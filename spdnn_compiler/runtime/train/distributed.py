"""One process or many: what ``torchrun`` sets up, as one small object the trainer asks.

``torchrun --nproc_per_node=N -m spdnn_compiler train ...`` sets RANK, WORLD_SIZE and
LOCAL_RANK; every rank then builds the same model from the same seed, and
DistributedDataParallel averages the gradients (gloo on CPU, NCCL on GPUs).

Faults: every rank dies with its agent (``runtime.workers.die_with_parent``: Linux's
parent-death signal plus a watchdog thread), so a ``kill -9`` of torchrun leaves no orphan
writing the run folder. Every collective has a timeout (``SPDNN_DIST_TIMEOUT`` seconds, default
600), and the error a dead or hung peer gives is turned into one :class:`ModelError` line by
:func:`peer_failure` (exit 2).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from datetime import timedelta

import torch
from torch import nn
from torch.nn.parallel import DistributedDataParallel

from ...errors import ModelError
from ..allocator import tune_allocator
from ..model.device import pick_device
from ..workers import die_with_parent

DEFAULT_TIMEOUT_S = 600.0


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
        ids = [self.local_rank] if self.device.type == "cuda" else None
        return DistributedDataParallel(model, device_ids=ids)

    def barrier(self) -> None:
        """Wait for every rank (no-op alone)."""
        if self.active:
            torch.distributed.barrier()


def setup(device: str) -> Dist:
    """Join the process group torchrun describes in the environment, or run alone; the
    allocator is tuned for training first (:func:`..allocator.tune_allocator`)."""
    tune_allocator()
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank, local_rank = int(os.environ.get("RANK", "0")), int(os.environ.get("LOCAL_RANK", "0"))
    dev = pick_device(device, local_rank)
    if world > 1 and not torch.distributed.is_initialized():
        die_with_parent(os.getppid())  # the torchrun agent: no orphan outlives it
        if dev.type == "cuda":
            torch.cuda.set_device(dev)
        backend = "nccl" if dev.type == "cuda" else "gloo"
        torch.distributed.init_process_group(backend, timeout=timedelta(seconds=_timeout()))
    return Dist(rank, world, local_rank, dev)


def _timeout() -> float:
    """Seconds a collective may wait for a peer (``SPDNN_DIST_TIMEOUT``, default 600)."""
    text = os.environ.get("SPDNN_DIST_TIMEOUT", "")
    try:
        value = float(text) if text else DEFAULT_TIMEOUT_S
    except ValueError:
        value = -1.0
    if not 0 < value < 1e7:
        raise ModelError(
            f"SPDNN_DIST_TIMEOUT must be a positive number of seconds, not {text[:40]!r}"
        )
    return value


def peer_failure(exc: BaseException) -> ModelError | None:
    """The one-line error for a collective that failed because a peer died or hung, else None."""
    if int(os.environ.get("WORLD_SIZE", "1") or 1) <= 1:
        return None  # alone: nothing to blame on a peer
    text = str(exc)
    markers = (
        "Connection closed by peer",
        "Connection reset",
        "timed out",
        "Timeout",
        "gloo",
        "NCCL",
        "Broken pipe",
    )
    if not isinstance(exc, torch.distributed.DistError) and not any(m in text for m in markers):
        return None
    first = next((line.strip() for line in text.splitlines() if line.strip()), type(exc).__name__)
    first = re.sub(r"^\[[^\]]*\]\s*", "", first)  # gloo's "[.../pair.cc:553] " source position
    rank = os.environ.get("RANK", "?")
    return ModelError(
        f"rank {rank}: another training process died or stopped answering ({first[:160]})",
        hint="see the other ranks' output; continue with the same command and --resume",
    )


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
