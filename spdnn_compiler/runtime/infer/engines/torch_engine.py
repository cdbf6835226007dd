"""The torch engine: the folded model (batch norm in the convs, channels-last) on the CPU or a
CUDA device; bf16 as bf16 weights."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from .. import fold
from .base import Engine
from .common import Target, rewrite


class TorchEngine(Engine):
    """The folded model (batch norm in the convs, channels-last) in torch; bf16 as bf16 weights."""

    name = "torch"

    def __init__(
        self,
        model: nn.Module,
        device: torch.device,
        precision: str,
        threads: int | None,
        shape: tuple[int, int, int] | None = None,
    ) -> None:
        super().__init__(precision, threads)
        self.device = device
        self.dtype = torch.bfloat16 if precision == "bf16" else torch.float32
        folded = rewrite(model, shape[0], (shape[1], shape[2])) if shape else model
        net = fold.channels_last(folded if shape else fold.inference_model(model))
        self.model = net.to(device=device, dtype=self.dtype).eval()

    def run(self, x: np.ndarray) -> np.ndarray:
        xt = torch.from_numpy(x).to(self.device, self.dtype)
        xt = xt.contiguous(memory_format=torch.channels_last)  # (N,C,H,W)
        with torch.inference_mode():
            out = self.model(xt)
        return np.ascontiguousarray(out.float().cpu().numpy())

    def settings(self) -> dict[str, Any]:
        return {**super().settings(), "device": str(self.device), "layout": "channels_last"}


def build(model: nn.Module, target: Target) -> Engine:
    """The registry's constructor (:data:`..engines.ENGINES`)."""
    shape = (target.channels, *target.size)
    return TorchEngine(model, target.device, target.precision, target.threads, shape)
