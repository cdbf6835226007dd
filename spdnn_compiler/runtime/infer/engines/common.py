"""What every engine shares: what it is built for (:class:`Target`), the rewritten model (batch
norm folded, concatenations split), its ONNX export (once per model and process, and kept on
disk across processes under its :func:`cache_key` when one is given: :mod:`.cache`) and the
check against eager torch. The refusal of a non-finite output needs no torch: it is in
:mod:`.base`."""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ....errors import ModelError
from .. import export, fold, split
from . import cache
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
    key: str | None = None  # the export's disk-cache key (cache_key), when it is kept there


_EXPORTED: dict[str, bytes] = {}  # ONNX bytes by model digest: export once per process
REWRITE_VERSION = 1  # the disk cache's entries are of this rewrite (its code is hashed as well)
# What produces the ONNX bytes besides the model: the rewrite's and the export's code (hashed,
# so any change to them is a new key) and the packages that write the file.
_CODE = (fold, split, export, sys.modules[__name__])
_PACKAGES = ("torch", "onnx", "onnxscript")


def _digest(model: nn.Module, channels: int, size: tuple[int, int]) -> str:
    """A digest of a model's class, weights, buffers and input shape."""
    h = hashlib.sha256(f"{type(model).__qualname__}:{channels}:{size}".encode())
    for name, tensor in model.state_dict().items():
        h.update(name.encode())
        h.update(tensor.detach().cpu().contiguous().view(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


@functools.cache
def _versions() -> str:
    """The rewrite's version (a hash of its and the export's code), the exporting packages'
    versions and Python's."""
    h = hashlib.sha256(f"{REWRITE_VERSION}:{sys.version}".encode())
    for module in _CODE:
        try:
            h.update(Path(str(module.__file__)).read_bytes())
        except OSError:  # no source file (a frozen install): REWRITE_VERSION stands alone
            h.update(module.__name__.encode())
    for name in _PACKAGES:
        try:
            h.update(f"{name}={importlib.metadata.version(name)}".encode())
        except importlib.metadata.PackageNotFoundError:
            h.update(f"{name}=none".encode())
    return h.hexdigest()


def cache_key(model: nn.Module, channels: int, size: tuple[int, int], source: str) -> str:
    """The disk cache's key for a model's export: its source sha256 (its architecture), its
    weights and input shape (:func:`_digest`) and :func:`_versions`. It hashes every weight:
    computed once per command, it is handed on (whether the export is cached, then the export
    read or kept: :func:`onnx_of`, :func:`forget`)."""
    parts = (source, _digest(model, channels, size), _versions())
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()


def rewrite(model: nn.Module, channels: int, size: tuple[int, int]) -> nn.Module:
    """The model as the engines run it: a copy with batch norm folded into the convs, convs over
    a channel concatenation split into a sum (:mod:`.split`, for convs with 3 or more outputs),
    and convs with 1-2 outputs as tap sums (:class:`.fold.TapSumConv`)."""
    example = torch.zeros(1, channels, *size)  # (1,C,H,W): the pieces' channel counts
    pieces = split.split_concat_convs(fold.fold_batchnorm(model), example, min_outputs=3)
    return fold.tap_sum_small_convs(pieces)


def onnx_of(
    model: nn.Module, channels: int, size: tuple[int, int], key: str | None = None
) -> bytes:
    """:func:`rewrite` of the model as ONNX bytes: exported once per model and process, and
    with ``key`` (its :func:`cache_key`, not hashed again here) read from and kept in the disk
    cache."""
    memo = _digest(model, channels, size) if key is None else key
    if memo not in _EXPORTED:
        data = cache.lookup(key) if key is not None else None
        if data is None:
            data = export.onnx_bytes(rewrite(model, channels, size), channels, size)
            if key is not None:
                cache.store(key, data)
        _EXPORTED.clear()  # keep one model's export only
        _EXPORTED[memo] = data
    return _EXPORTED[memo]


def forget(key: str | None) -> None:
    """Drop the process's export and, with ``key`` (a :func:`cache_key`), its disk cache entry
    (its engine disagreed with torch: the next :func:`onnx_of` exports it afresh)."""
    _EXPORTED.clear()
    if key is not None:
        cache.drop(key)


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
