"""What the benchmark knows besides its timings: FLOPs, a memory estimate, the machine, the table.

FLOPs count a multiply-add as 2 and cover convs and dense layers, per sample (as the compiler
counts them). The memory estimate is the sum of every layer's output at batch 1 and the model's
own size (an upper bound of what is alive at once), scaled to the asked size and batch, plus
the input and the weights; a run whose estimate exceeds the available memory is refused before
anything is allocated.
"""

from __future__ import annotations

import importlib.metadata
import os
import platform
import statistics
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

from ...errors import ModelError
from ...version import __version__
from ..model.plan import plan_from_spec_yaml
from .benchrecords import BenchMeta, BenchRecord, CpuInfo

MEMORY_SHARE = 0.8  # of the available memory a bench may plan to use


def spec_flops(spec_yaml: str) -> int:
    """FLOPs per sample of a merged spec, as the compiler counts them (``shapes.graph_cost``)."""
    flops = plan_from_spec_yaml(spec_yaml, "<spec>").flops
    if flops is None:
        raise ModelError("the spec has no graph to count FLOPs on")
    return flops


def count_flops(model: nn.Module, channels: int, size: tuple[int, int]) -> int:
    """FLOPs per sample of one forward pass, counted on the convs and dense layers it runs."""
    total = 0

    def hook(module: nn.Module, inputs: tuple[Any, ...], output: torch.Tensor) -> None:
        nonlocal total
        if isinstance(module, nn.Linear):
            total += 2 * module.in_features * output[0].numel()
        elif isinstance(module, nn.Conv1d | nn.Conv2d | nn.Conv3d):
            per_output = module.in_channels // module.groups * int(np.prod(module.kernel_size))
            total += 2 * per_output * output[0].numel()

    kinds = (nn.Conv1d, nn.Conv2d, nn.Conv3d, nn.Linear)
    handles = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, kinds)]
    was_training = model.training
    model.eval()
    try:
        with torch.inference_mode():
            model(torch.zeros(1, channels, *size))
    finally:
        model.train(was_training)
        for h in handles:
            h.remove()
    return total


def model_flops(
    model: nn.Module,
    channels: int,
    size: tuple[int, int],
    spec_yaml: str | None = None,
    spec_size: tuple[int, int] | None = None,
) -> int:
    """FLOPs per sample: the compiler's figure for a spec at its own size, else counted."""
    if spec_yaml is not None and (spec_size is None or tuple(spec_size) == tuple(size)):
        return spec_flops(spec_yaml)
    return count_flops(model, channels, size)


def activation_bytes(model: nn.Module, channels: int, size: tuple[int, int]) -> int:
    """Bytes of every leaf module's float32 output for one sample at ``size``."""
    total = 0

    def hook(module: nn.Module, inputs: tuple[Any, ...], output: Any) -> None:
        nonlocal total
        if isinstance(output, torch.Tensor):
            total += output[0].numel() * 4

    leaves = [m for m in model.modules() if not list(m.children())]
    handles = [m.register_forward_hook(hook) for m in leaves]
    try:
        with torch.inference_mode():
            model.eval()(torch.zeros(1, channels, *size))
    finally:
        for h in handles:
            h.remove()
    return total


def available_memory() -> int:
    """Bytes the system says are available (MemAvailable; physical pages otherwise)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            for line in handle.read(1 << 16).splitlines():
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))


def estimate_memory(
    model: nn.Module,
    channels: int,
    own_size: tuple[int, int],
    size: tuple[int, int],
    batch: int,
) -> int:
    """Estimated peak bytes of a forward pass at ``size`` and ``batch`` (see the module doc)."""
    per_pixel = activation_bytes(model, channels, own_size) / (own_size[0] * own_size[1])
    pixels = size[0] * size[1] * batch
    weights = sum(p.numel() * p.element_size() for p in model.parameters())
    return int(per_pixel * pixels + 4 * channels * pixels + 2 * weights)


def check_memory(
    model: nn.Module,
    channels: int,
    own_size: tuple[int, int],
    size: tuple[int, int],
    batches: Sequence[int],
) -> int:
    """Refuse (ModelError naming the estimate) a size and batch that cannot fit in memory."""
    need = estimate_memory(model, channels, own_size, size, max(batches))
    free = available_memory()
    if need > MEMORY_SHARE * free:
        raise ModelError(
            f"bench at {size[0]}x{size[1]}, batch {max(batches)} needs about {need / 1e9:,.1f} GB "
            f"(estimate: the layers' outputs, input and weights); {free / 1e9:,.1f} GB available",
            hint="use a smaller --size or --batch",
        )
    return need


def cpu_info() -> CpuInfo:
    """The CPU's model name, logical CPU count and its vector/matrix flags."""
    model, flags = platform.processor() or platform.machine(), list[str]()
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as handle:
            text = handle.read(1 << 20)
        for line in text.splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name":
                model = value.strip()
            elif key.strip() == "flags" and not flags:
                wanted = ("avx", "amx", "fma", "f16c", "sse4", "vnni")
                flags = sorted(f for f in value.split() if f.startswith(wanted))
    except OSError:
        pass
    return CpuInfo(model=model, logical_cpus=os.cpu_count(), flags=flags)


def versions() -> dict[str, str | None]:
    """Versions of Python, spdnnc and the engines' packages (None when not installed)."""
    found: dict[str, str | None] = {"python": platform.python_version(), "spdnnc": __version__}
    for name in ("torch", "numpy", "onnxruntime", "openvino"):
        try:
            found[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            found[name] = None
    return found


def load_average() -> float:
    """The 1-minute load average (0 where the system has none)."""
    try:
        return float(os.getloadavg()[0])
    except OSError:
        return 0.0


def spread(times: Sequence[float]) -> float:
    """Relative spread of repeats: (75th - 25th percentile) / median."""
    if len(times) < 2:
        return 0.0
    q1, median, q3 = np.percentile(times, [25, 50, 75])
    return float((q3 - q1) / median) if median > 0 else 0.0


def median(times: Sequence[float]) -> float:
    """The median of repeats."""
    return float(statistics.median(times))


COLUMNS = ("backend", "prec", "batch", "fps", "median", "spread", "s/MP", "GFLOP/s", "of matmul")


def row(rec: BenchRecord) -> list[str]:
    """A record's cells under :data:`COLUMNS`; K models stepped in turn: ``train xK``."""
    models = rec.models or 1
    return [
        f"{rec.backend} x{models}" if models > 1 else rec.backend,  # fps is per model
        rec.precision,
        str(rec.batch),
        f"{rec.fps:.1f}",
        f"{rec.fps_median:.1f}",
        f"{rec.spread:.0%}",
        f"{rec.seconds_per_megapixel:.3f}",
        f"{rec.gflops:.1f}",
        f"{rec.fraction_of_matmul:.2f}",
    ]


def format_table(records: Sequence[BenchRecord], meta: BenchMeta | None = None) -> str:
    """The records as an aligned text table (best fps, median, spread), then the run's context."""
    rows = [list(COLUMNS), *(row(rec) for rec in records)]
    widths = [max(len(r[i]) for r in rows) for i in range(len(COLUMNS))]
    lines = [
        "  ".join(
            cell.ljust(w) if i < 2 else cell.rjust(w)
            for i, (cell, w) in enumerate(zip(row, widths, strict=True))
        ).rstrip()
        for row in rows
    ]
    if records and meta is not None:
        lines += context(records, meta)
    return "\n".join(lines) + "\n"


def context(records: Sequence[BenchRecord], meta: BenchMeta) -> list[str]:
    """The lines under the table: the matmul, the load, what training rows mean, the goals."""
    mm = meta.matmul
    lines = [
        f"matmul: best {mm.best_gflops:.1f} GFLOP/s (median {mm.median_gflops:.1f}, "
        f"spread {mm.spread:.0%}; float32 torch.mm {mm.size}²), {meta.threads} "
        f"threads, {meta.clock}; input {meta.size}; fps and of matmul: best of "
        f"{meta.repeats} rounds",
        f"load average: {meta.load_before:.2f} before, {meta.load_after:.2f} after "
        f"({meta.cpu.logical_cpus} CPUs)",
    ]
    if any(r.backend == "train" for r in records):
        lines.append(
            "train: SGD steps (forward, backward, update), FLOPs counted as 3× forward"
            + "; train xK: K models stepped in turn, fps per model, GFLOP/s of all K"
            * any((r.models or 1) > 1 for r in records)
        )
    for precision, goal in meta.goals.items():
        verdict = "met" if goal.met else f"missed by {goal.goal - goal.fraction_of_matmul:.2f}"
        lines.append(
            f"goal {precision} batch 1 >= {goal.goal} of matmul: {goal.backend} "
            f"{goal.fraction_of_matmul:.2f} ({verdict})"
        )
    return lines
