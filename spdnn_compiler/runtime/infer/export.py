"""ONNX export of a depth model (dynamic batch axis), checked against ONNX Runtime."""

from __future__ import annotations

import contextlib
import io
import logging
import os
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from ...errors import Location, ModelError, OutputError
from ...fileio import write_atomic

TOLERANCE = 1e-4  # max abs difference allowed between ONNX Runtime and torch
INPUT_NAME = "x"


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """Silence torch.onnx's progress lines, warnings and log records while exporting."""
    logger = logging.getLogger("torch.onnx")
    level = logger.level
    logger.setLevel(logging.ERROR)
    sink = io.StringIO()
    try:
        with (
            warnings.catch_warnings(),
            contextlib.redirect_stdout(sink),
            contextlib.redirect_stderr(sink),
        ):
            warnings.simplefilter("ignore")
            yield
    finally:
        logger.setLevel(level)


def onnx_bytes(model: nn.Module, channels: int, size: tuple[int, int]) -> bytes:
    """The model as an ONNX file (opset of the dynamo exporter), batch axis dynamic."""
    was_training = model.training
    model.eval()
    example = torch.rand(2, channels, *size)
    try:
        with quiet():
            program = torch.onnx.export(
                _Named(model),
                (example,),
                None,
                dynamo=True,
                dynamic_shapes={INPUT_NAME: {0: torch.export.Dim("batch")}},
                input_names=[INPUT_NAME],
                output_names=["depth"],
                verbose=False,
            )
            if program is None:  # only when exporting to a file; not the case here
                raise ModelError("the ONNX exporter returned nothing")
            data: bytes = program.model_proto.SerializeToString()
    except ModelError:
        raise
    except Exception as exc:  # the exporter's many failure types (unsupported ops, guards)
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise ModelError(
            f"the model cannot be exported to ONNX: {type(exc).__name__}: {first}"[:400],
            hint="the emitted models export; a hand-written one may use an unsupported operator",
        ) from None
    finally:
        model.train(was_training)
    return data


class _Named(nn.Module):
    """A wrapper whose forward names its input ``x``, whatever the model calls it."""

    def __init__(self, inner: nn.Module) -> None:
        super().__init__()
        self.inner = inner

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.inner(x)
        return out


def ort_session(model: bytes | str | Path, threads: int | None = None, spin: bool = True) -> Any:
    """An ONNX Runtime CPU session: all graph optimisations, sequential execution; ``spin``
    False: idle intra-op threads sleep instead of spinning (a stream whose reading and writing
    threads need the cores between passes)."""
    try:
        import onnxruntime as ort  # late: optional (the onnx extra)
    except ImportError:
        raise ModelError("ONNX Runtime is not installed", hint="pip install onnxruntime") from None
    options = ort.SessionOptions()
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.log_severity_level = 3  # errors only
    if not spin:
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    if threads is not None:
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
    source = str(model) if isinstance(model, Path) else model
    try:
        return ort.InferenceSession(source, options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types
        where = Location(str(model)) if isinstance(model, str | Path) else None
        raise ModelError(f"ONNX Runtime cannot load the model: {exc}"[:400], where) from None


def run_onnx(session: Any, x: np.ndarray) -> np.ndarray:
    """Run a session on one float32 batch and return its first output."""
    name = session.get_inputs()[0].name
    outputs = session.run(None, {name: np.ascontiguousarray(x, dtype=np.float32)})
    return np.asarray(outputs[0])


def max_difference(
    model: nn.Module,
    session: Any,
    channels: int,
    size: tuple[int, int],
    batch: int = 2,
    device: torch.device | None = None,
) -> float:
    """Max abs difference between torch (on ``device``) and ONNX Runtime on a seeded input."""
    generator = torch.Generator().manual_seed(0)
    x = torch.rand(batch, channels, *size, generator=generator)  # (N,C,H,W)
    where = device or torch.device("cpu")
    was_training = model.training
    model.eval()
    try:
        with torch.inference_mode():
            expected = model.to(where)(x.to(where)).float().cpu().numpy()
    finally:
        model.to("cpu").train(was_training)
    got = run_onnx(session, x.numpy())
    if got.shape != expected.shape:
        raise ModelError(f"ONNX Runtime gives shape {got.shape}, torch {expected.shape}")
    return float(np.max(np.abs(got - expected)))


def check_writable(path: Path) -> None:
    """Refuse early (before the slow export) a path that cannot be written."""
    if path.is_dir():
        raise OutputError("cannot write: it is a folder", Location(str(path)))
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise OutputError(f"cannot write: {folder} is not a folder", Location(str(path)))
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write: the folder {folder} is not writable", Location(str(path)))


def export_onnx(
    model: nn.Module,
    path: Path,
    channels: int,
    size: tuple[int, int],
    device: torch.device | None = None,
) -> float:
    """Write ``model`` to ``path`` as ONNX and return ONNX Runtime's max abs difference to torch.

    The file is written atomically (a temporary file beside it, then a rename) only after ONNX
    Runtime agrees with torch to 1e-4 at batch 2; otherwise :class:`ModelError`.
    """
    path = Path(path)
    check_writable(path)
    data = onnx_bytes(model, channels, size)
    diff = max_difference(model, ort_session(data), channels, size, device=device)
    if not diff <= TOLERANCE:  # also refuses NaN
        raise ModelError(
            f"ONNX Runtime disagrees with torch by {diff:.3g} (more than {TOLERANCE:g})",
            Location(str(path)),
            hint="the ONNX file was not written",
        )
    write_atomic(path, data)
    return diff
