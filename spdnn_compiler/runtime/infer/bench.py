"""Inference (and training) speed of a depth model per backend, against the machine's matmul rate.

Honest by construction: every backend (at every batch size and precision) and a large float32
``torch.mm`` are timed *interleaved in rounds* (one call each per round, ``repeats`` rounds after
``warmup`` untimed calls), so machine load hits them alike; the denominator is the *best-of*
matmul rate; each record has its best and median time and the spread of its repeats
(interquartile range / median); the load average is read before and after, and a warning is
given when a spread exceeds 20 % or the load exceeds the thread count. ``clock="cpu"`` times one
thread by the process's CPU time, which neighbours on a shared machine disturb far less.

Backends: "eager" (the model as written); "folded" (:func:`.engines.common.rewrite`: batch norm
folded into the convs, convs over a concatenation split into sums, 1-2 output convs as tap sums,
channels-last; :class:`.engines.torch_engine.TorchEngine`); "compile" (``torch.compile`` of the
folded model, frozen weights); "onnxruntime" and "openvino" (:mod:`.engines`). Each is checked
against eager (1e-4 in fp32; bf16 records carry their difference). A training step counts 3
times the forward FLOPs. The runners are :mod:`.bench_runners`; this module runs the rounds and
writes the records, their goals and warnings.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn

from ...errors import ModelError
from ..allocator import tune_allocator
from ..model.device import resolve_precision
from . import benchinfo
from .bench_runners import (
    MATMUL_SIZE,
    TOLERANCE,
    Runner,
    Timed,
    accepts,
    inputs_for,
    matmul_gflops,
    matmul_runner,
    prepare,
    timed,
    torch_threads,
    train_runner,
)
from .benchinfo import count_flops, format_table, model_flops, spec_flops
from .benchrecords import BenchMeta, BenchRecord, Goal, MatmulRate, Timing
from .options import Clock

__all__ = [
    "ALIASES",
    "BACKENDS",
    "CLOCKS",
    "MATMUL_SIZE",
    "SPREAD_WARNING",
    "TOLERANCE",
    "BenchMeta",
    "BenchRecord",
    "BenchRun",
    "Runner",
    "accepts",
    "bench",
    "count_flops",
    "format_table",
    "goals",
    "matmul_gflops",
    "matmul_runner",
    "model_flops",
    "spec_flops",
    "timed",
    "torch_threads",
    "warnings",
]

BACKENDS = ("eager", "folded", "compile", "onnxruntime", "openvino")
ALIASES = {"onnx": "onnxruntime"}
SPREAD_WARNING = 0.20
CLOCKS = {Clock.WALL.value: time.perf_counter, Clock.CPU.value: time.process_time}
MATMUL = Timing(backend="matmul", precision="fp32", batch=1)  # timed beside, never recorded


def _check_arguments(
    wanted: Sequence[str], batches: Sequence[int], repeats: int, warmup: int
) -> None:
    unknown = [b for b in wanted if b not in BACKENDS]
    if unknown:
        raise ModelError(f"unknown backend {unknown[0]!r}; choose from {', '.join(BACKENDS)}")
    if not batches or any(b < 1 for b in batches):
        raise ModelError("batch sizes must be at least 1")
    if repeats < 1 or warmup < 0:
        raise ModelError("repeats must be at least 1 and warm-up runs at least 0")


@dataclass
class BenchRun:
    """The records of one benchmark, what it ran on, and its warnings."""

    records: list[BenchRecord]
    meta: BenchMeta
    warnings: list[str]

    def to_json(self) -> dict[str, Any]:
        """The ``--json`` document."""
        records = [r.to_json() for r in self.records]
        return {"meta": self.meta.model_dump(), "records": records, "warnings": self.warnings}


def _finish(item: Timed, size: tuple[int, int], threads: int, mm_best: float) -> BenchRecord:
    """The record of one timed thing: best, median, spread, rates, fraction of matmul; a
    training record's rates per model and of all its models (a round steps each once)."""
    best, med = min(item.times), benchinfo.median(item.times)
    batch = item.record.batch
    gflops = item.flops / best / 1e9
    fps = batch / best
    train = item.record.backend == "train"
    return BenchRecord(
        **dict(item.record),
        threads=threads,
        size=f"{size[0]}x{size[1]}",
        seconds=best,
        seconds_median=med,
        seconds_max=max(item.times),
        spread=benchinfo.spread(item.times),
        fps=fps,
        fps_median=batch / med,
        seconds_per_megapixel=best / (batch * size[0] * size[1] / 1e6),
        gflops=gflops,
        gflops_median=item.flops / med / 1e9,
        matmul_gflops=mm_best,
        fraction_of_matmul=gflops / mm_best,
        fraction_of_matmul_median=item.flops / med / 1e9 / mm_best,
        train_samples_per_s=fps if train else None,
        model_samples_per_s=fps * (item.record.models or 1) if train else None,
    )


def bench(
    model: nn.Module,
    channels: int,
    size: tuple[int, int],
    batches: Sequence[int] = (1, 8),
    threads: int | None = None,
    backends: Sequence[str] = ("eager", "folded", "onnxruntime", "openvino"),
    precisions: Sequence[str] = ("fp32",),
    compile: bool = False,
    train: bool = False,
    train_models: int = 1,
    repeats: int = 10,
    warmup: int = 3,
    flops: int | None = None,
    log: Callable[[str], None] | None = None,
    matmul_size: int = MATMUL_SIZE,
    clock: str = "wall",
    own_size: tuple[int, int] | None = None,
) -> BenchRun:
    """Time every backend × precision × batch and the matmul, interleaved in rounds, into
    :class:`.benchrecords.BenchRecord` records. bf16 runs only where the CPU has fast bf16
    (skipped with a log line elsewhere), eager in fp32 only; ``clock="cpu"`` needs one thread;
    engines that are not installed are skipped with a log line."""
    say = log or (lambda _line: None)
    wanted = [ALIASES.get(b, b) for b in backends]
    wanted += ["compile"] if compile and "compile" not in wanted else []
    _check_arguments(wanted, batches, repeats, warmup)
    _check_clock(clock, threads)
    threads = 1 if clock == "cpu" else threads
    model = model.eval()
    _check_model(model, channels, size, own_size or size, batches)
    per_sample = flops if flops is not None else count_flops(model, channels, size)
    plan = _plan(wanted, precisions, say)
    tune_allocator()  # as predict and eval run: no page-fault tax on each call
    load_before, tick = benchinfo.load_average(), CLOCKS[clock]
    with torch_threads(threads) as used:
        items = prepare(model, channels, size, plan, batches, used, per_sample, say)
        if train:  # a training step counts 3 times the forward FLOPs
            items += [
                _train_item(model, channels, size, b, per_sample, train_models) for b in batches
            ]
        mm = Timed(matmul_runner(matmul_size), MATMUL, 2 * matmul_size**3)
        _rounds([mm, *items], repeats, warmup, tick)
    records = _records(items, size, used, mm.flops / min(mm.times) / 1e9, say)
    meta = BenchMeta(
        clock="process CPU time, 1 thread" if clock == "cpu" else "wall clock",
        threads=used,
        size=f"{size[0]}x{size[1]}",
        flops_per_sample=per_sample,
        repeats=repeats,
        warmup=warmup,
        malloc="freed memory kept (glibc M_TRIM_THRESHOLD 1 GiB, M_MMAP_THRESHOLD 32 MiB)",
        matmul=_matmul_rate(mm, matmul_size),
        load_before=load_before,
        load_after=benchinfo.load_average(),
        cpu=benchinfo.cpu_info(),
        versions=benchinfo.versions(),
        goals=goals(records),
    )
    return BenchRun(records, meta, warnings(records, meta))


def _train_item(
    model: nn.Module,
    channels: int,
    size: tuple[int, int],
    batch: int,
    per_sample: int,
    models: int = 1,
) -> Timed:
    """One SGD step at ``batch`` of each of ``models`` copies in turn, ready to time."""
    x = inputs_for(batch, channels, size)
    steps = [train_runner(model, x) for _ in range(models)]

    def step() -> None:
        for one in steps:
            one()

    rec = Timing(backend="train", precision="fp32", batch=batch, models=models)
    return Timed(step, rec, 3 * per_sample * batch * models)


def _check_model(
    model: nn.Module,
    channels: int,
    size: tuple[int, int],
    own: tuple[int, int],
    batches: Sequence[int],
) -> None:
    """Refuse a model that fails at its own size (where the memory estimate is measured, batch
    1) or at the size asked, or whose largest batch would not fit in memory."""
    accepts(model, channels, own)
    benchinfo.check_memory(model, channels, own, size, batches)
    if tuple(own) != tuple(size):
        accepts(model, channels, size)


def _records(
    items: Sequence[Timed],
    size: tuple[int, int],
    threads: int,
    mm_best: float,
    say: Callable[[str], None],
) -> list[BenchRecord]:
    """The record of every timed item, each said in a log line."""
    records = [_finish(item, size, threads, mm_best) for item in items]
    for rec in records:
        say(f"{rec.label}: {rec.fps:.1f} fps")
    return records


def _check_clock(clock: str, threads: int | None) -> None:
    if clock not in CLOCKS:
        raise ModelError(f"unknown clock {clock!r}; choose wall or cpu")
    if clock == "cpu" and threads not in (None, 1):
        raise ModelError("--clock cpu times one thread: drop --threads or give --threads 1")


def _plan(
    wanted: Sequence[str], precisions: Sequence[str], say: Callable[[str], None]
) -> list[tuple[str, str]]:
    """Every (backend, precision) to run: eager, ONNX Runtime and training in fp32 only; bf16
    nowhere (with a log line) where the CPU has no fast bf16."""
    fp32_only = ("eager", "onnxruntime", "train")
    plan = [(b, p) for p in precisions for b in wanted if p == "fp32" or b not in fp32_only]
    if "bf16" in precisions:
        try:
            resolve_precision("bf16", torch.device("cpu"))
        except ModelError as exc:
            say(f"bf16: skipped ({exc.message})")
            plan = [(b, p) for b, p in plan if p != "bf16"]
    return plan


def _rounds(items: Sequence[Timed], repeats: int, warmup: int, tick: Callable[[], float]) -> None:
    """``warmup`` untimed calls of each, then ``repeats`` rounds of one timed call of each."""
    for item in items:
        for _ in range(warmup):
            item.run()
    for _ in range(repeats):  # rounds: the matmul, then every item once
        for item in items:
            item.times.append(timed(item.run, tick))


def _matmul_rate(mm: Timed, matmul_size: int) -> MatmulRate:
    """The matmul's best and median rate and the spread of its repeats."""
    return MatmulRate(
        size=matmul_size,
        best_gflops=mm.flops / min(mm.times) / 1e9,
        median_gflops=mm.flops / benchinfo.median(mm.times) / 1e9,
        spread=benchinfo.spread(mm.times),
    )


def goals(records: Sequence[BenchRecord]) -> dict[str, Goal]:
    """Issue 17's goals at batch 1: best fp32 engine >= 0.65, best bf16 >= 1.5 of matmul."""
    found: dict[str, Goal] = {}
    for precision, target in (("fp32", 0.65), ("bf16", 1.5)):
        rows = [
            r for r in records if r.precision == precision and r.batch == 1 and r.backend != "train"
        ]
        if rows:
            best = max(rows, key=lambda r: r.fraction_of_matmul)
            found[precision] = Goal(
                backend=best.backend,
                fraction_of_matmul=best.fraction_of_matmul,
                goal=target,
                met=best.fraction_of_matmul >= target,
            )
    return found


def warnings(records: Sequence[BenchRecord], meta: BenchMeta) -> list[str]:
    """Spread above 20 % (a record or the matmul) and load above the thread count."""
    found = []
    noisy = [r.label for r in records if r.spread > SPREAD_WARNING]
    if meta.matmul.spread > SPREAD_WARNING:
        noisy.insert(0, "matmul")
    if noisy:
        found.append(
            f"spread of repeats above {SPREAD_WARNING:.0%} for {', '.join(noisy)}: "
            "the machine is busy; compare best figures, or use --clock cpu"
        )
    load = max(meta.load_before, meta.load_after)
    if load > meta.threads:
        found.append(
            f"load average {meta.load_before:.2f} before, {meta.load_after:.2f} after, "
            f"above the {meta.threads} thread(s) timed: other processes share the cores"
        )
    return found
