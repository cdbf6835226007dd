"""Inference (and training) speed of a depth model per backend, against the machine's matmul rate.

Every figure is the median of ``repeats`` timed runs after ``warmup`` untimed ones, timed with
``time.perf_counter``. FLOPs count a multiply-add as 2 and cover convs and dense layers, per
sample (as the compiler counts them); a training step counts 3 times the forward FLOPs (forward,
and a backward that costs about twice as much). The matmul rate is a large float32 ``torch.mm``
measured in the same run with the same threads, before and after the models.

Backends: "eager" (the model as written, ``torch.inference_mode``); "folded" (a copy with batch
norm folded into the convs, convs with 1-2 outputs as tap sums, channels-last weights and input);
"onnx" (that folded model exported to ONNX, run by ONNX Runtime with every graph optimisation,
sequential execution, ``threads`` intra-op threads); "compile" (``torch.compile`` of the folded
model: inductor, static shapes, frozen weights). Each rewritten backend is checked against eager
to 1e-4 on the benchmark's own input.
"""

from __future__ import annotations

import contextlib
import copy
import statistics
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from ...errors import ModelError
from . import fold

BACKENDS = ("eager", "folded", "onnx", "compile")
TOLERANCE = 1e-4  # a rewritten backend must agree with eager to this (max abs difference)
MATMUL_SIZE = 2048

Runner = Callable[[], object]


def spec_flops(spec_yaml: str) -> int:
    """FLOPs per sample of a merged spec, as the compiler counts them (``shapes.graph_cost``)."""
    from ...pipeline import compile_specs
    from ...shapes import graph_cost
    from ...spec import parse_spec
    from ..train.model import CANONICAL_FILE

    compiled = compile_specs([parse_spec(spec_yaml, CANONICAL_FILE)])
    return graph_cost(compiled.merge.contracted).flops


def count_flops(model: nn.Module, channels: int, size: tuple[int, int]) -> int:
    """FLOPs per sample of one forward pass, counted on the convs and dense layers it runs."""
    total = 0

    def conv_hook(module: nn.Module, inputs: tuple[Any, ...], output: torch.Tensor) -> None:
        nonlocal total
        assert isinstance(module, nn.Conv1d | nn.Conv2d | nn.Conv3d)
        per_output = module.in_channels // module.groups * int(np.prod(module.kernel_size))
        total += 2 * per_output * output[0].numel()

    def linear_hook(module: nn.Module, inputs: tuple[Any, ...], output: torch.Tensor) -> None:
        nonlocal total
        assert isinstance(module, nn.Linear)
        total += 2 * module.in_features * output[0].numel()

    handles = []
    for m in model.modules():
        if isinstance(m, nn.Conv1d | nn.Conv2d | nn.Conv3d):
            handles.append(m.register_forward_hook(conv_hook))
        elif isinstance(m, nn.Linear):
            handles.append(m.register_forward_hook(linear_hook))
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


Clock = Callable[[], float]


def time_runs(
    run: Runner, repeats: int, warmup: int, clock: Clock = time.perf_counter
) -> list[float]:
    """Seconds of each of ``repeats`` calls of ``run`` after ``warmup`` untimed ones."""
    for _ in range(warmup):
        run()
    times = []
    for _ in range(repeats):
        start = clock()
        run()
        times.append(clock() - start)
    return times


def matmul_times(
    repeats: int, n: int = MATMUL_SIZE, clock: Clock = time.perf_counter
) -> list[float]:
    """Seconds per ``n × n`` float32 ``torch.mm`` (current torch threads)."""
    generator = torch.Generator().manual_seed(0)
    a = torch.rand(n, n, generator=generator)
    b = torch.rand(n, n, generator=generator)
    out = torch.empty(n, n)
    return time_runs(lambda: torch.mm(a, b, out=out), repeats, 2, clock)


def matmul_gflops(threads: int | None = None, repeats: int = 10, n: int = MATMUL_SIZE) -> float:
    """The machine's float32 matmul rate in GFLOP/s with ``threads`` (median of repeats)."""
    with torch_threads(threads):
        return 2 * n**3 / statistics.median(matmul_times(repeats, n)) / 1e9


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
    return torch.rand(batch, channels, *size, generator=generator)


def _agree(name: str, got: np.ndarray | torch.Tensor, expected: torch.Tensor) -> float:
    """Max abs difference of a backend to eager; a ModelError past the tolerance."""
    diff = float(np.max(np.abs(np.asarray(got, dtype=np.float32) - expected.numpy())))
    if not diff <= TOLERANCE:
        raise ModelError(f"the {name} backend disagrees with eager by {diff:.3g}")
    return diff


class _Backend:
    """One way of running the model: ``runner(x)`` returns a no-argument callable."""

    def __init__(self, name: str, prepare: Callable[[torch.Tensor], tuple[Runner, Any]]) -> None:
        self.name = name
        self.prepare = prepare


def _eager(model: nn.Module) -> _Backend:
    def prepare(x: torch.Tensor) -> tuple[Runner, Any]:
        def run() -> torch.Tensor:
            with torch.inference_mode():
                return model(x)

        return run, run()

    return _Backend("eager", prepare)


def _folded(model: nn.Module) -> _Backend:
    folded = fold.inference_model(model)

    def prepare(x: torch.Tensor) -> tuple[Runner, Any]:
        xc = x.contiguous(memory_format=torch.channels_last)

        def run() -> torch.Tensor:
            with torch.inference_mode():
                return folded(xc)

        return run, run()

    return _Backend("folded", prepare)


def _compiled(model: nn.Module) -> _Backend:
    """torch.compile (inductor, static shapes, weights frozen) of the folded model."""
    import torch._inductor.config as inductor

    compiled = torch.compile(fold.inference_model(model), dynamic=False)

    def prepare(x: torch.Tensor) -> tuple[Runner, Any]:
        xc = x.contiguous(memory_format=torch.channels_last)

        def run() -> torch.Tensor:
            with torch.no_grad():
                return compiled(xc)

        with inductor.patch(freezing=True):  # the first call compiles: convs fused with ReLU
            first = run()
        return run, first

    return _Backend("compile", prepare)


def _onnx(model: nn.Module, channels: int, size: tuple[int, int], threads: int) -> _Backend:
    from . import export

    rewritten = fold.tap_sum_small_convs(fold.fold_batchnorm(model))  # ORT folds BN itself too
    session = export.ort_session(export.onnx_bytes(rewritten, channels, size), threads)

    def prepare(x: torch.Tensor) -> tuple[Runner, Any]:
        array = np.ascontiguousarray(x.numpy())
        name = session.get_inputs()[0].name

        def run() -> object:
            return session.run(None, {name: array})[0]

        return run, run()

    return _Backend("onnx", prepare)


def onnx_available() -> bool:
    """Whether ONNX Runtime can be imported."""
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return False
    return True


def _train_runner(model: nn.Module, x: torch.Tensor) -> Runner:
    """One SGD step (forward, MSE loss, backward, Nesterov momentum update) on a model copy."""
    net = copy.deepcopy(model).train()
    for p in net.parameters():
        p.requires_grad_(True)
    opt = torch.optim.SGD(net.parameters(), lr=0.01, momentum=0.9, nesterov=True)
    target = torch.rand(x.shape[0], 1, *x.shape[2:], generator=torch.Generator().manual_seed(1))

    def step() -> None:
        opt.zero_grad(set_to_none=True)
        loss = F.mse_loss(net(x), target)
        loss.backward()
        opt.step()

    return step


def _record(
    backend: str,
    batch: int,
    times: list[float],
    flops: float,
    size: tuple[int, int],
    threads: int,
) -> dict[str, Any]:
    seconds = statistics.median(times)
    megapixels = batch * size[0] * size[1] / 1e6
    gflops = flops * batch / seconds / 1e9
    return {
        "backend": backend,
        "batch": batch,
        "threads": threads,
        "size": f"{size[0]}x{size[1]}",
        "seconds": seconds,
        "seconds_min": min(times),
        "seconds_max": max(times),
        "fps": batch / seconds,
        "seconds_per_megapixel": seconds / megapixels,
        "gflops": gflops,
    }


def bench(
    model: nn.Module,
    channels: int,
    size: tuple[int, int],
    batches: Sequence[int] = (1, 8),
    threads: int | None = None,
    backends: Sequence[str] = ("eager", "folded", "onnx"),
    compile: bool = False,
    train: bool = False,
    repeats: int = 10,
    warmup: int = 3,
    flops: int | None = None,
    log: Callable[[str], None] | None = None,
    matmul_size: int = MATMUL_SIZE,
    clock: Clock = time.perf_counter,
) -> list[dict[str, Any]]:
    """One record per (backend, batch), plus ("train", batch) records with ``train=True``.

    Each record has ``backend``, ``batch``, ``threads``, ``size``, ``seconds`` (median, and
    ``seconds_min``/``seconds_max``), ``fps``, ``seconds_per_megapixel``, ``gflops`` (achieved),
    ``matmul_gflops`` and ``fraction_of_matmul``; rewritten backends add ``max_abs_diff`` to
    eager, train records ``train_samples_per_s``. ``flops`` is per sample (counted when None);
    ``matmul_size`` is the side of the square matmul that measures the machine's rate. ``clock``
    is wall-clock time; ``time.thread_time`` with one thread measures the work alone, which
    other processes on a shared machine disturb less.
    "onnx" is skipped (with a ``log`` line) when ONNX Runtime is not installed.
    """
    say = log or (lambda _line: None)
    wanted = list(backends) + (["compile"] if compile and "compile" not in backends else [])
    unknown = [b for b in wanted if b not in BACKENDS]
    if unknown:
        raise ModelError(f"unknown backend {unknown[0]!r}; choose from {', '.join(BACKENDS)}")
    if not batches or any(b < 1 for b in batches):
        raise ModelError("batch sizes must be at least 1")
    if repeats < 1 or warmup < 0:
        raise ModelError("repeats must be at least 1 and warm-up runs at least 0")
    model = model.eval()
    accepts(model, channels, size)
    per_sample = flops if flops is not None else count_flops(model, channels, size)
    records: list[dict[str, Any]] = []
    with torch_threads(threads) as used:
        mm = matmul_times(repeats, matmul_size, clock)
        makers: dict[str, Callable[[], _Backend]] = {
            "eager": lambda: _eager(model),
            "folded": lambda: _folded(model),
            "compile": lambda: _compiled(model),
            "onnx": lambda: _onnx(model, channels, size, used),
        }
        for name in wanted:
            if name == "onnx" and not onnx_available():
                say("onnx: skipped (ONNX Runtime is not installed: pip install onnxruntime)")
                continue
            backend = makers[name]()
            for batch in batches:
                x = _inputs(batch, channels, size)
                run, first = backend.prepare(x)
                rec = _record(
                    name, batch, time_runs(run, repeats, warmup, clock), per_sample, size, used
                )
                if name != "eager":
                    with torch.inference_mode():
                        rec["max_abs_diff"] = _agree(name, first, model(x))
                records.append(rec)
                say(f"{name} batch {batch}: {rec['fps']:.1f} fps")
        if train:
            for batch in batches:
                step = _train_runner(model, _inputs(batch, channels, size))
                rec = _record(
                    "train",
                    batch,
                    time_runs(step, repeats, warmup, clock),
                    3 * per_sample,
                    size,
                    used,
                )
                rec["train_samples_per_s"] = rec["fps"]
                records.append(rec)
                say(f"train batch {batch}: {rec['fps']:.1f} samples/s")
        mm += matmul_times(repeats, matmul_size, clock)
    rate = 2 * matmul_size**3 / statistics.median(mm) / 1e9
    for rec in records:
        rec["matmul_size"] = matmul_size
        rec["matmul_gflops"] = rate
        rec["fraction_of_matmul"] = rec["gflops"] / rate
    return records


COLUMNS = (
    ("backend", "backend", "{}"),
    ("batch", "batch", "{}"),
    ("fps", "fps", "{:.1f}"),
    ("seconds_per_megapixel", "s/MP", "{:.3f}"),
    ("gflops", "GFLOP/s", "{:.1f}"),
    ("fraction_of_matmul", "of matmul", "{:.2f}"),
)


def format_table(records: Sequence[dict[str, Any]]) -> str:
    """The records as an aligned text table, with the matmul rate and threads underneath."""
    rows = [[title for _, title, _ in COLUMNS]]
    for rec in records:
        rows.append([fmt.format(rec[key]) for key, _, fmt in COLUMNS])
    widths = [max(len(r[i]) for r in rows) for i in range(len(COLUMNS))]
    lines = [
        "  ".join(
            cell.ljust(w) if i == 0 else cell.rjust(w)
            for i, (cell, w) in enumerate(zip(row, widths, strict=True))
        ).rstrip()
        for row in rows
    ]
    if records:
        first = records[0]
        lines.append(
            f"matmul: {first['matmul_gflops']:.1f} GFLOP/s "
            f"(float32 torch.mm {first['matmul_size']}², "
            f"{first['threads']} threads); input {first['size']}"
        )
        if any(r["backend"] == "train" for r in records):
            lines.append(
                "train: SGD steps (forward, backward, update), FLOPs counted as 3× forward"
            )
    return "\n".join(lines) + "\n"
