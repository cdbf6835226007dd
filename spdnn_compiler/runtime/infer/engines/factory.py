"""Building an engine from the registry (:data:`.ENGINES`), checked against eager torch."""

from __future__ import annotations

import importlib

import torch
from torch import nn

from ....errors import ModelError
from ...allocator import tune_allocator
from ...model.device import pick_device, resolve_precision
from . import AUTO, pick
from .base import Engine
from .common import TOLERANCE, Target, forget, max_difference


def make_engine(
    model: nn.Module,
    channels: int,
    size: tuple[int, int],
    engine: str = AUTO,
    precision: str = "fp32",
    device: str | torch.device = "cpu",
    threads: int | None = None,
    streaming: bool = False,
    images: int | None = None,
    key: str | None = None,
) -> Engine:
    """An engine for ``model`` (checked against eager torch to 1e-4 when fp32).

    ``streaming``: the engine will mostly serve :meth:`Engine.stream` (OpenVINO then also
    compiles a throughput-tuned model for an async queue). ``images``: the job's size when
    known (:class:`.common.Target`). ``key``: the export's disk-cache key
    (:func:`.common.cache_key`), when it is kept there (:mod:`.cache`); an engine built from a
    cached export that disagrees with torch is built again from a fresh one. Freed memory is
    kept in the process from now on (:func:`...allocator.tune_allocator`).
    """
    where = device if isinstance(device, torch.device) else pick_device(device)
    precision = resolve_precision(precision, where).value
    tune_allocator()
    name = pick(engine, where, precision)
    module = importlib.import_module(f"{__package__}.{name}_engine")
    target = Target(channels, size, where, precision, threads, streaming, images, key)
    built: Engine = module.build(model, target)
    if precision == "fp32" and where.type == "cpu":
        diff = max_difference(built, model, channels, size)
        if not diff <= TOLERANCE and key is not None and name != "torch":
            forget(key)  # a cached export: built again, exported anew
            built = module.build(model, target)
            diff = max_difference(built, model, channels, size)
        if not diff <= TOLERANCE:  # also refuses NaN (a model with non-finite weights)
            forget(key)
            raise ModelError(
                f"the {name} engine disagrees with torch by {diff:.3g} (more than {TOLERANCE:g})",
                hint="use --engine torch",
            )
    return built
