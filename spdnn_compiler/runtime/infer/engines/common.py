"""What every engine shares: what it is built for (:class:`Target`), the rewritten model (batch
norm folded, concatenations split), its ONNX export (once per model and process) and the check
against eager torch. The kept heap and the refusal of a non-finite output need no torch: they
are in :mod:`.base`."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from ....errors import ModelError
from .. import export, fold
from ..split import split_concat_convs
from .base import Engine, finite

TOLERANCE = 1e-4  # an fp32 engine must agree with eager torch to this (max abs difference)


@dataclass(frozen=True)
class Target:
    """What an engine is built for, the second argument of each engine module's
    ``build(model, target)``: the input's channels and (H, W), the device, the precision (fp32
    or bf16, resolved), the intra-op threads, whether it will mostly serve
    :meth:`.base.Engine.stream`, and the images it will run when the job is known to be that
    small (None: unknown or many; torch then skips the slower-to-build rewrite for a few:
    :data:`.torch_engine.FEW_IMAGES`)."""

    channels: int
    size: tuple[int, int]
    device: torch.device
    precision: str
    threads: int | None
    streaming: bool = False
    images: int | None = None


_EXPORTED: dict[str, bytes] = {}  # ONNX bytes by model digest: export once per process


def _digest(model: nn.Module, channels: int, size: tuple[int, int]) -> str:
    """A digest of a model's class, weights, buffers and input shape."""
    h = hashlib.sha256(f"{type(model).__qualname__}:{channels}:{size}".encode())
    for name, tensor in model.state_dict().items():
        h.update(name.encode())
        h.update(tensor.detach().cpu().contiguous().view(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def rewrite(model: nn.Module, channels: int, size: tuple[int, int]) -> nn.Module:
    """The model as the engines run it: a copy with batch norm folded into the convs, convs over
    a channel concatenation split into a sum (:mod:`.split`, for convs with 3 or more outputs),
    and convs with 1-2 outputs as tap sums (:class:`.fold.TapSumConv`)."""
    example = torch.zeros(1, channels, *size)  # (1,C,H,W): the pieces' channel counts
    split = split_concat_convs(fold.fold_batchnorm(model), example, min_outputs=3)
    return fold.tap_sum_small_convs(split)


def onnx_of(model: nn.Module, channels: int, size: tuple[int, int]) -> bytes:
    """:func:`rewrite` of the model as ONNX bytes (exported once per model and process)."""
    key = _digest(model, channels, size)
    if key not in _EXPORTED:
        _EXPORTED.clear()  # keep one model's export only
        _EXPORTED[key] = export.onnx_bytes(rewrite(model, channels, size), channels, size)
    return _EXPORTED[key]


def max_difference(engine: Engine, model: nn.Module, channels: int, size: tuple[int, int]) -> float:
    """Max abs difference between an engine and eager torch (fp32, CPU) on a seeded input."""
    generator = torch.Generator().manual_seed(0)
    x = torch.rand(1, channels, *size, generator=generator)  # (1,C,H,W)
    with torch.inference_mode():
        expected = finite(model.eval()(x).numpy(), "a random input")
    got = engine(x.numpy())
    if got.shape != expected.shape:
        raise ModelError(
            f"the {engine.name} engine gives shape {got.shape}, torch {expected.shape}"
        )
    return float(np.max(np.abs(got - expected)))
