"""The optimisation recipe as code: optimizer, learning rate per step, autocast, convergence.

Every function here is pure or builds one object from :class:`ResolvedSettings`, so the
learning rate of step k is a function of k (and, under the plateau schedule, of the validation
losses so far, which the checkpoint's history keeps): a resumed run needs no scheduler state.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import torch
from torch import nn

from ..model.config import Optimizer, Precision, ResolvedSettings, Schedule

CONVERGED_GAIN = 0.01  # converged: the best validation loss improved < 1 % over the window
CONVERGENCE_WINDOW = 3  # epochs, when patience is 0 (no early stopping)
PLATEAU_FACTOR = 0.1  # the plateau schedule divides the lr by 10 at a plateau ...
PLATEAU_LEVELS = 2  # ... twice; a plateau at lr / 100 is convergence


def make_optimizer(model: nn.Module, s: ResolvedSettings) -> torch.optim.Optimizer:
    """SGD (Nesterov when momentum > 0) or AdamW; no weight decay on biases and norms."""
    decay = [p for p in model.parameters() if p.requires_grad and p.ndim > 1]
    rest = [p for p in model.parameters() if p.requires_grad and p.ndim <= 1]
    groups = [
        {"params": decay, "weight_decay": s.weight_decay},
        {"params": rest, "weight_decay": 0.0},
    ]
    if s.optimizer is Optimizer.ADAMW:
        return torch.optim.AdamW(groups, lr=s.lr, betas=(s.momentum, 0.999))
    return torch.optim.SGD(groups, lr=s.lr, momentum=s.momentum, nesterov=s.momentum > 0)


def lr_at(
    step: int, total: int, steps_per_epoch: int, s: ResolvedSettings, level: int = 0
) -> float:
    """The learning rate of optimizer step ``step`` (0-based) of ``total``; ``level``: the
    plateau schedule's divisions so far (:func:`plateau`)."""
    warmup = min(int(round(s.warmup_epochs * steps_per_epoch)), max(total - 1, 0))
    if s.schedule is Schedule.ONECYCLE:  # linear up over 30 %, cosine down to lr / 1e4
        peak = max(int(0.3 * total), 1)
        if step < peak:
            return s.lr * (0.04 + 0.96 * step / peak)
        frac = (step - peak) / max(total - peak, 1)
        return s.lr * (1e-4 + (1 - 1e-4) * 0.5 * (1 + math.cos(math.pi * min(frac, 1.0))))
    if step < warmup:
        return s.lr * (step + 1) / (warmup + 1)
    if s.schedule is Schedule.COSINE:
        frac = (step - warmup) / max(total - warmup, 1)
        return s.lr * (0.01 + 0.99 * 0.5 * (1 + math.cos(math.pi * min(frac, 1.0))))
    if s.schedule is Schedule.PLATEAU:
        return s.lr * PLATEAU_FACTOR**level
    return s.lr


@contextlib.contextmanager
def autocast(precision: Precision, device: torch.device) -> Iterator[None]:
    """bf16 autocast around the forward pass, or nothing for fp32."""
    if precision is Precision.BF16:
        with torch.autocast(device_type=device.type, dtype=torch.bfloat16):
            yield
    else:
        yield


@dataclass(frozen=True)
class Convergence:
    """Whether the validation loss has stopped improving."""

    converged: bool
    window: int
    gain: float  # relative improvement of the best loss over the last ``window`` epochs


def convergence(val_losses: Sequence[float], patience: int) -> Convergence:
    """Converged when the best loss of the last K epochs beats the best before by < 1 %."""
    window = patience or CONVERGENCE_WINDOW
    if len(val_losses) <= window:
        return Convergence(False, window, math.inf)
    before = min(val_losses[:-window])
    recent = min(val_losses[-window:])
    gain = (before - recent) / before if before > 0 else 0.0
    return Convergence(gain < CONVERGED_GAIN, window, gain)


def plateau(val_losses: Sequence[float], patience: int) -> tuple[int, Convergence]:
    """The plateau schedule after these epochs: its level (lr divisions, at most
    :data:`PLATEAU_LEVELS`) and whether it has converged (a plateau at the last level).

    A plateau is the convergence rule over the window, with every epoch of the window trained
    at the current level (so each level gets at least ``window`` epochs)."""
    window = patience or CONVERGENCE_WINDOW
    level, start = 0, 0
    for end in range(1, len(val_losses) + 1):
        if level == PLATEAU_LEVELS:
            break
        if end - start >= window and convergence(val_losses[:end], patience).converged:
            level, start = level + 1, end
    state = convergence(val_losses, patience)
    done = level == PLATEAU_LEVELS and len(val_losses) - start >= window and state.converged
    return level, Convergence(done, window, state.gain)


def lr_level(val_losses: Sequence[float], s: ResolvedSettings) -> int:
    """The ``level`` of :func:`lr_at` after these epochs: the plateau schedule's, else 0."""
    return plateau(val_losses, s.patience)[0] if s.schedule is Schedule.PLATEAU else 0


def run_convergence(val_losses: Sequence[float], s: ResolvedSettings) -> Convergence:
    """The convergence state of a run: the rule itself, or the plateau schedule's last level."""
    if s.schedule is Schedule.PLATEAU:
        return plateau(val_losses, s.patience)[1]
    return convergence(val_losses, s.patience)
