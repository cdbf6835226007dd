"""The torch engine: the rewritten model (:func:`.common.rewrite`: batch norm in the convs,
concatenations split, tap sums; channels-last) on the CPU or a CUDA device; bf16 as bf16
weights. A job of at most :data:`FEW_IMAGES` images runs :func:`..fold.inference_model` instead
(the same without the concat split): the split traces the model and runs it once to build,
which a few passes never win back."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from .. import fold
from .base import Engine
from .common import Target, rewrite

# Images: a job of at most this many skips the concat split. Measured on the 2-core AMD EPYC
# (AVX2), paper-gray, background runs paused, fresh processes: the model builds in 18 ms
# without the split, 84 ms with it (first pass 30 vs 17 ms). A pass at 2 threads takes 10.5-11.5
# ms either way in about half the processes, and 18-20 ms without the split against 11 ms with
# it in the others (1 thread: 18 ms either way, or 41 vs 26 ms). A job runs 3 passes besides
# its images (the check against torch, 2 warm-ups): the split pays from ~4.6 images in the slow
# processes, never in the others.
FEW_IMAGES = 4


class TorchEngine(Engine):
    """The model rewritten for inference in torch, channels-last; bf16 as bf16 weights.

    ``shape`` (C,H,W): the full rewrite for that input (:func:`.common.rewrite`); None: batch
    norm folded and tap sums only (:func:`..fold.inference_model`), quicker to build."""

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
        self.rewrite = "split" if shape else "folded"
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
        return {
            **super().settings(),
            "device": str(self.device),
            "layout": "channels_last",
            "rewrite": self.rewrite,
        }


def build(model: nn.Module, target: Target) -> Engine:
    """The registry's constructor (:data:`..engines.ENGINES`): the full rewrite, unless the job
    is known to be at most :data:`FEW_IMAGES` images."""
    few = target.images is not None and target.images <= FEW_IMAGES
    shape = None if few else (target.channels, *target.size)
    return TorchEngine(model, target.device, target.precision, target.threads, shape)
