"""Inference (and training) speed of a depth model per backend, against the machine's matmul rate.

Honest by construction: every backend (at every batch size and precision) and a large float32
``torch.mm`` are timed *interleaved in rounds* (one call each per round, ``repeats`` rounds after
``warmup`` untimed calls), so machine load hits them alike; the denominator is the *best-of*
matmul rate; each record has its best and median time and the spread of its repeats
(interquartile range / median); the load average is read before and after, and a warning is
given when a spread exceeds 20 % or the load exceeds the thread count. ``clock="cpu"`` times one
thread by the process's CPU time, which neighbours on a shared machine disturb far less.

Backends: "eager" (the model as written); "folded" (:func:`.engines.rewrite`: batch norm folded
into the convs, convs over a concatenation split into sums, 1-2 output convs as tap sums,
channels-last; :class:`.engines.TorchEngine`); "compile" (``torch.compile``
of the folded model, frozen weights); "onnxruntime" and "openvino" (:mod:`.engines`). Each is
checked against eager (1e-4 in fp32; bf16 records carry their difference). A training step
counts 3 times the forward FLOPs.
"""

from __future__ import annotations

import contextlib
import copy
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from ...errors import ModelError
from . import benchinfo, engines
from .benchinfo import count_flops, format_table, model_flops, spec_flops  # noqa: F401

BACKENDS = ("eager", "folded", "compile", "onnxruntime", "openvino")
ALIASES = {"onnx": "onnxruntime"}
TOLERANCE = engines.TOLERANCE
MATMUL_SIZE = 2048
SPREAD_WARNING = 0.20
CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
Runner = Callable[[], object]


@contextlib.contextmanager
def torch_threads(threads: int | None) -> Iterator[int]:
    """Run with ``threads`` intra-op threads (restored afterwards); yields the count in use."""
    before = torch.get_num_threads()
    if threads is not None:
        if threads < 1:
            raise ModelError(f"--threads must be at least 1, not {threads}")
        torch.set_num_threads(threads)
    try:
        yield torch.get_num_threads()
    finally:
        torch.set_num_threads(before)


def matmul_runner(n: int = MATMUL_SIZE) -> Runner:
    """One ``n × n`` float32 ``torch.mm`` into a preallocated output."""
    generator = torch.Generator().manual_seed(0)
    a, b = torch.rand(n, n, generator=generator), torch.rand(n, n, generator=generator)
    out = torch.empty(n, n)
    return lambda: torch.mm(a, b, out=out)


def matmul_gflops(threads: int | None = None, repeats: int = 10, n: int = MATMUL_SIZE) -> float:
    """The machine's float32 matmul rate in GFLOP/s with ``threads`` (best of repeats)."""
    run = matmul_runner(n)
    with torch_threads(threads):
        run()
        best = min(_timed(run, time.perf_counter) for _ in range(repeats))
    return 2 * n**3 / best / 1e9


def _timed(run: Runner, clock: Callable[[], float]) -> float:
    start = clock()
    run()
    return clock() - start


def accepts(model: nn.Module, channels: int, size: tuple[int, int]) -> None:
    """Refuse (ModelError) a model that fails on input of shape (1, channels, *size)."""
    try:
        with torch.inference_mode():
            model(torch.zeros(1, channels, *size))
    except Exception as exc:  # a shape mismatch inside the model's forward
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise ModelError(
            f"the model does not accept input of shape (N, {channels}, {size[0]}, {size[1]}): "
            f"{type(exc).__name__}: {first}"[:400],
            hint="an emitted model runs at the size of its spec only (see its INPUT_SHAPE)",
        ) from None


def _inputs(batch: int, channels: int, size: tuple[int, int]) -> torch.Tensor:
    generator = torch.Generator().manual_seed(batch)
    return torch.rand(batch, channels, *size, generator=generator)  # (N,C,H,W)


@dataclass
class _Timed:
    """One timed thing: its runner, its record's fixed fields and its times."""

    run: Runner
    record: dict[str, Any]
    flops: float  # per call
    times: list[float] = field(default_factory=list)


def _engine_runner(
    name: str, model: nn.Module, channels: int, size: tuple[int, int], precision: str, threads: int
) -> tuple[Callable[[torch.Tensor], Runner], dict[str, Any]]:
    """A maker of runners (given the input) for a backend, and its settings."""
    if name == "eager":
        if precision != "fp32":
            raise ModelError("the eager backend runs fp32 only")

        def eager(x: torch.Tensor) -> Runner:
            def run() -> torch.Tensor:
                with torch.inference_mode():
                    return model(x)

            return run

        return eager, {"engine": "torch", "precision": "fp32", "threads": threads}
    if name == "compile":
        return _compiled(model, precision), {"engine": "torch.compile", "precision": precision}
    engine_name = "torch" if name == "folded" else name
    engine = engines.make_engine(
        model, channels, size, engine_name, precision, "cpu", threads, streaming=False
    )

    def prepared(x: torch.Tensor) -> Runner:
        array = np.ascontiguousarray(x.numpy())
        return lambda: engine(array)

    return prepared, engine.settings()


def _compiled(model: nn.Module, precision: str) -> Callable[[torch.Tensor], Runner]:
    """torch.compile (inductor, static shapes, weights frozen) of the folded model."""
    import torch._inductor.config as inductor

    from . import fold

    dtype = torch.bfloat16 if precision == "bf16" else torch.float32
    compiled = torch.compile(fold.inference_model(model).to(dtype), dynamic=False)

    def prepare(x: torch.Tensor) -> Runner:
        xc = x.to(dtype).contiguous(memory_format=torch.channels_last)

        def run() -> torch.Tensor:
            with torch.no_grad():
                return compiled(xc)

        with inductor.patch(freezing=True):  # the first call compiles: convs fused with ReLU
            run()
        return run

    return prepare


def _train_runner(model: nn.Module, x: torch.Tensor) -> Runner:
    """One SGD step (forward, MSE loss, backward, Nesterov momentum update) on a model copy."""
    net = copy.deepcopy(model).train()
    for p in net.parameters():
        p.requires_grad_(True)
    opt = torch.optim.SGD(net.parameters(), lr=0.01, momentum=0.9, nesterov=True)
    target = torch.rand(x.shape[0], 1, *x.shape[2:], generator=torch.Generator().manual_seed(1))

    def step() -> None:
        opt.zero_grad(set_to_none=True)
        F.mse_loss(net(x), target).backward()
        opt.step()

    return step


def _difference(name: str, precision: str, got: object, expected: torch.Tensor) -> float:
    """Max abs difference to eager fp32; a ModelError past the tolerance in fp32."""
    value = got.float().numpy() if isinstance(got, torch.Tensor) else np.asarray(got)
    diff = float(np.max(np.abs(value.astype(np.float32) - expected.numpy())))
    if precision == "fp32" and not diff <= TOLERANCE:
        raise ModelError(f"the {name} backend disagrees with eager by {diff:.3g}")
    return diff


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

    records: list[dict[str, Any]]
    meta: dict[str, Any]
    warnings: list[str]

    def to_json(self) -> dict[str, Any]:
        """The ``--json`` document."""
        return {"meta": self.meta, "records": self.records, "warnings": self.warnings}


def _prepare(
    model: nn.Module,
    channels: int,
    size: tuple[int, int],
    plan: Sequence[tuple[str, str]],
    batches: Sequence[int],
    used: int,
    per_sample: int,
    say: Callable[[str], None],
) -> list[_Timed]:
    """Every (backend, precision, batch) ready to run, checked against eager."""
    items: list[_Timed] = []
    for name, precision in plan:
        try:
            maker, settings = _engine_runner(name, model, channels, size, precision, used)
        except ModelError as exc:
            if name in ("onnxruntime", "openvino") and not engines.installed(name):
                say(f"{name}: skipped ({exc.message})")
                continue
            raise
        for batch in batches:
            x = _inputs(batch, channels, size)
            run = maker(x)
            rec = {"backend": name, "precision": precision, "batch": batch, "settings": settings}
            if name != "eager":
                with torch.inference_mode():
                    rec["max_abs_diff"] = _difference(name, precision, run(), model(x))
            items.append(_Timed(run, rec, per_sample * batch))
    return items


def _finish(item: _Timed, size: tuple[int, int], threads: int, mm_best: float) -> dict[str, Any]:
    """The record of one timed thing: best, median, spread, rates, fraction of matmul."""
    best, med = min(item.times), benchinfo.median(item.times)
    batch = item.record["batch"]
    gflops = item.flops / best / 1e9
    return {
        **item.record,
        "threads": threads,
        "size": f"{size[0]}x{size[1]}",
        "seconds": best,
        "seconds_median": med,
        "seconds_max": max(item.times),
        "spread": benchinfo.spread(item.times),
        "fps": batch / best,
        "fps_median": batch / med,
        "seconds_per_megapixel": best / (batch * size[0] * size[1] / 1e6),
        "gflops": gflops,
        "gflops_median": item.flops / med / 1e9,
        "matmul_gflops": mm_best,
        "fraction_of_matmul": gflops / mm_best,
        "fraction_of_matmul_median": item.flops / med / 1e9 / mm_best,
    }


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
    repeats: int = 10,
    warmup: int = 3,
    flops: int | None = None,
    log: Callable[[str], None] | None = None,
    matmul_size: int = MATMUL_SIZE,
    clock: str = "wall",
    own_size: tuple[int, int] | None = None,
) -> BenchRun:
    """Time every backend × precision × batch and the matmul, interleaved in rounds.

    Records: ``backend``, ``precision``, ``batch``, ``threads``, ``size``, ``seconds`` (best),
    ``seconds_median``, ``seconds_max``, ``spread``, ``fps`` (best), ``fps_median``,
    ``seconds_per_megapixel``, ``gflops`` (best), ``matmul_gflops`` (best-of), and
    ``fraction_of_matmul`` (best / best-of matmul; ``_median`` beside it); rewritten backends add
    ``max_abs_diff`` to eager, train records ``train_samples_per_s``. bf16 runs only where the
    CPU has fast bf16 (skipped with a log line elsewhere); eager runs fp32 only. ``clock="cpu"``
    needs one thread. Engines that are not installed are skipped with a log line.
    """
    say = log or (lambda _line: None)
    wanted = [ALIASES.get(b, b) for b in backends]
    wanted += ["compile"] if compile and "compile" not in wanted else []
    _check_arguments(wanted, batches, repeats, warmup)
    if clock not in CLOCKS:
        raise ModelError(f"unknown clock {clock!r}; choose wall or cpu")
    if clock == "cpu" and threads not in (None, 1):
        raise ModelError("--clock cpu times one thread: drop --threads or give --threads 1")
    threads = 1 if clock == "cpu" else threads
    model = model.eval()
    own = own_size or size  # where the memory estimate is measured (batch 1)
    accepts(model, channels, own)
    benchinfo.check_memory(model, channels, own, size, batches)
    if tuple(own) != tuple(size):
        accepts(model, channels, size)
    per_sample = flops if flops is not None else count_flops(model, channels, size)
    fp32_only = ("eager", "onnxruntime", "train")
    plan = [(b, p) for p in precisions for b in wanted if p == "fp32" or b not in fp32_only]
    if "bf16" in precisions:
        try:
            engines.check_precision("bf16", torch.device("cpu"))
        except ModelError as exc:
            say(f"bf16: skipped ({exc.message})")
            plan = [(b, p) for b, p in plan if p != "bf16"]
    engines.keep_heap()  # as predict and eval run: no page-fault tax on each call
    load_before, tick = benchinfo.load_average(), CLOCKS[clock]
    with torch_threads(threads) as used:
        items = _prepare(model, channels, size, plan, batches, used, per_sample, say)
        if train:
            for batch in batches:
                step = _train_runner(model, _inputs(batch, channels, size))
                rec = {"backend": "train", "precision": "fp32", "batch": batch, "settings": {}}
                items.append(_Timed(step, rec, 3 * per_sample * batch))
        mm = _Timed(matmul_runner(matmul_size), {"batch": 1}, 2 * matmul_size**3)
        for item in [mm, *items]:
            for _ in range(warmup):
                item.run()
        for _ in range(repeats):  # rounds: the matmul, then every item once
            for item in [mm, *items]:
                item.times.append(_timed(item.run, tick))
    mm_best = mm.flops / min(mm.times) / 1e9
    records = [_finish(item, size, used, mm_best) for item in items]
    for rec in records:
        if rec["backend"] == "train":
            rec["train_samples_per_s"] = rec["fps"]
        say(f"{rec['backend']} {rec['precision']} batch {rec['batch']}: {rec['fps']:.1f} fps")
    meta = {
        "clock": "process CPU time, 1 thread" if clock == "cpu" else "wall clock",
        "threads": used,
        "size": f"{size[0]}x{size[1]}",
        "flops_per_sample": per_sample,
        "repeats": repeats,
        "warmup": warmup,
        "malloc": "freed memory kept (glibc M_TRIM_THRESHOLD 1 GiB, M_MMAP_THRESHOLD 32 MiB)",
        "matmul": {
            "size": matmul_size,
            "best_gflops": mm_best,
            "median_gflops": mm.flops / benchinfo.median(mm.times) / 1e9,
            "spread": benchinfo.spread(mm.times),
        },
        "load_before": load_before,
        "load_after": benchinfo.load_average(),
        "cpu": benchinfo.cpu_info(),
        "versions": benchinfo.versions(),
    }
    meta["goals"] = goals(records)
    return BenchRun(records, meta, warnings(records, meta))


def goals(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Issue 17's goals at batch 1: best fp32 engine >= 0.65, best bf16 >= 1.5 of matmul."""
    found: dict[str, Any] = {}
    for precision, target in (("fp32", 0.65), ("bf16", 1.5)):
        rows = [
            r for r in records
            if r["precision"] == precision and r["batch"] == 1 and r["backend"] != "train"
        ]  # fmt: skip
        if rows:
            best = max(rows, key=lambda r: r["fraction_of_matmul"])
            found[precision] = {
                "backend": best["backend"],
                "fraction_of_matmul": best["fraction_of_matmul"],
                "goal": target,
                "met": best["fraction_of_matmul"] >= target,
            }
    return found


def warnings(records: Sequence[dict[str, Any]], meta: dict[str, Any]) -> list[str]:
    """Spread above 20 % (a record or the matmul) and load above the thread count."""
    found = []
    noisy = [f"{r['backend']} {r['precision']} batch {r['batch']}" for r in records
             if r["spread"] > SPREAD_WARNING]  # fmt: skip
    if meta["matmul"]["spread"] > SPREAD_WARNING:
        noisy.insert(0, "matmul")
    if noisy:
        found.append(
            f"spread of repeats above {SPREAD_WARNING:.0%} for {', '.join(noisy)}: "
            "the machine is busy; compare best figures, or use --clock cpu"
        )
    load = max(meta["load_before"], meta["load_after"])
    if load > meta["threads"]:
        found.append(
            f"load average {meta['load_before']:.2f} before, {meta['load_after']:.2f} after, "
            f"above the {meta['threads']} thread(s) timed: other processes share the cores"
        )
    return found
