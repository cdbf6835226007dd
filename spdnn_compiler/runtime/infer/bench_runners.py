"""What the benchmark times: one runner per backend, precision and batch, and the matmul.

Each runner is a call without arguments (its input prepared beforehand); every rewritten backend
is checked against eager before it is timed (1e-4 in fp32; bf16 records carry their
difference). :mod:`.bench` times them interleaved in rounds and writes the records.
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
from . import engines, fold
from .benchrecords import Timing
from .engines import common
from .engines.factory import make_engine

TOLERANCE = common.TOLERANCE
MATMUL_SIZE = 2048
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
        best = min(timed(run, time.perf_counter) for _ in range(repeats))
    return 2 * n**3 / best / 1e9


def timed(run: Runner, clock: Callable[[], float]) -> float:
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


def inputs_for(batch: int, channels: int, size: tuple[int, int]) -> torch.Tensor:
    generator = torch.Generator().manual_seed(batch)
    return torch.rand(batch, channels, *size, generator=generator)  # (N,C,H,W)


@dataclass
class Timed:
    """One timed thing: its runner, its record's fixed fields and its times."""

    run: Runner
    record: Timing
    flops: float  # per call
    times: list[float] = field(default_factory=list)


def engine_runner(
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
    engine = make_engine(
        model, channels, size, engine_name, precision, "cpu", threads, streaming=False
    )

    def prepared(x: torch.Tensor) -> Runner:
        array = np.ascontiguousarray(x.numpy())
        return lambda: engine(array)

    return prepared, engine.settings()


def _compiled(model: nn.Module, precision: str) -> Callable[[torch.Tensor], Runner]:
    """torch.compile (inductor, static shapes, weights frozen) of the folded model."""
    import torch._inductor.config as inductor  # late: ~2 s, paid only with --compile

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


def train_runner(model: nn.Module, x: torch.Tensor) -> Runner:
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


def difference(name: str, precision: str, got: object, expected: torch.Tensor) -> float:
    """Max abs difference to eager fp32; a ModelError past the tolerance in fp32."""
    value = got.float().numpy() if isinstance(got, torch.Tensor) else np.asarray(got)
    diff = float(np.max(np.abs(value.astype(np.float32) - expected.numpy())))
    if precision == "fp32" and not diff <= TOLERANCE:
        raise ModelError(f"the {name} backend disagrees with eager by {diff:.3g}")
    return diff


def prepare(
    model: nn.Module,
    channels: int,
    size: tuple[int, int],
    plan: Sequence[tuple[str, str]],
    batches: Sequence[int],
    used: int,
    per_sample: int,
    say: Callable[[str], None],
) -> list[Timed]:
    """Every (backend, precision, batch) ready to run, checked against eager."""
    items: list[Timed] = []
    for name, precision in plan:
        try:
            maker, settings = engine_runner(name, model, channels, size, precision, used)
        except ModelError as exc:
            if name in ("onnxruntime", "openvino") and not engines.installed(name):
                say(f"{name}: skipped ({exc.message})")
                continue
            raise
        for batch in batches:
            x = inputs_for(batch, channels, size)
            run = maker(x)
            diff = None
            if name != "eager":
                with torch.inference_mode():
                    diff = difference(name, precision, run(), model(x))
            rec = Timing(
                backend=name,
                precision=precision,
                batch=batch,
                settings=settings,
                max_abs_diff=diff,
            )
            items.append(Timed(run, rec, per_sample * batch))
    return items
