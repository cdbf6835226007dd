"""Inference engines: one interface over torch, ONNX Runtime and OpenVINO.

An :class:`Engine` maps a float32 batch (N,C,H,W) in [0, 1] to the model's output (N,1,H,W),
depth / 80 m, as a float32 numpy array. ``torch`` runs the model with batch norm folded into the
convs, convs over a concatenation split into a sum of convs (:func:`rewrite`), in channels-last
(on the CPU or a CUDA device); ``onnxruntime`` and ``openvino`` run that rewritten model
exported to ONNX (CPU only). ``auto`` picks the fastest installed engine for the
device and precision: OpenVINO, then ONNX Runtime, then torch (torch on CUDA).

Precision: ``fp32`` everywhere (OpenVINO is told ``INFERENCE_PRECISION_HINT=f32``, since its
default on a CPU with AMX or AVX-512 BF16 is bf16); ``bf16`` only where the device has fast bf16
(:func:`..model.device.bf16_is_fast`) and with torch or OpenVINO (ONNX Runtime's CPU kernels are
fp32). Every engine built by :func:`make_engine` is checked against eager torch in fp32 (1e-4).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import importlib.util
from typing import Any

import numpy as np
import torch
from torch import nn

from ...errors import ModelError
from ..model.device import pick_device, resolve_precision
from .engine import Engine

ENGINES = ("torch", "onnxruntime", "openvino")
CHOICES = (*ENGINES, "auto")
TOLERANCE = 1e-4  # an fp32 engine must agree with eager torch to this (max abs difference)


def installed(name: str) -> bool:
    """Whether an engine's package can be imported (torch always can)."""
    if name == "torch":
        return True
    return importlib.util.find_spec(name) is not None


def pick(engine: str, device: torch.device, precision: str = "fp32") -> str:
    """The engine to use: ``auto`` resolved, an uninstalled or impossible choice refused."""
    if engine == "auto":
        if device.type != "cpu":
            return "torch"
        order = ("openvino", "torch") if precision == "bf16" else ("openvino", "onnxruntime")
        return next((e for e in order if installed(e)), "torch")
    if engine not in ENGINES:
        raise ModelError(f"unknown engine {engine!r}; choose from {', '.join(CHOICES)}")
    if not installed(engine):
        extra = "onnx" if engine == "onnxruntime" else "openvino"
        raise ModelError(
            f"--engine {engine}: {engine} is not installed",
            hint=f"pip install 'spdnn-compiler[{extra}]' (or pip install {engine})",
        )
    if engine != "torch" and device.type != "cpu":
        raise ModelError(
            f"--engine {engine} runs on the CPU only", hint="use --engine torch for --device cuda"
        )
    if engine == "onnxruntime" and precision == "bf16":
        raise ModelError(
            "ONNX Runtime runs this model in fp32 only",
            hint="use --engine openvino or torch for --precision bf16",
        )
    return engine


class TorchEngine(Engine):
    """The folded model (batch norm in the convs, channels-last) in torch; bf16 as bf16 weights."""

    name = "torch"

    def __init__(
        self,
        model: nn.Module,
        device: torch.device,
        precision: str,
        threads: int | None,
        shape: tuple[int, int, int] | None = None,
    ) -> None:
        from . import fold

        super().__init__(precision, threads)
        self.device = device
        self.dtype = torch.bfloat16 if precision == "bf16" else torch.float32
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
        return {**super().settings(), "device": str(self.device), "layout": "channels_last"}


class OrtEngine(Engine):
    """ONNX Runtime on the CPU: every graph optimisation, sequential execution."""

    name = "onnxruntime"

    def __init__(self, onnx: bytes, threads: int | None) -> None:
        from . import export

        super().__init__("fp32", threads)
        self.session = export.ort_session(onnx, threads)
        self.input = self.session.get_inputs()[0].name

    def run(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(self.session.run(None, {self.input: x})[0])

    def settings(self) -> dict[str, Any]:
        return {
            **super().settings(),
            "graph_optimization_level": "ORT_ENABLE_ALL",
            "execution_mode": "ORT_SEQUENTIAL",
        }


_EXPORTED: dict[str, bytes] = {}  # ONNX bytes by model digest: export once per process


def _digest(model: nn.Module, channels: int, size: tuple[int, int]) -> str:
    """A digest of a model's class, weights, buffers and input shape."""
    import hashlib

    h = hashlib.sha256(f"{type(model).__qualname__}:{channels}:{size}".encode())
    for name, tensor in model.state_dict().items():
        h.update(name.encode())
        h.update(tensor.detach().cpu().contiguous().view(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def rewrite(model: nn.Module, channels: int, size: tuple[int, int]) -> nn.Module:
    """The model as the engines run it: a copy with batch norm folded into the convs, convs over
    a channel concatenation split into a sum (:mod:`.split`, for convs with 3 or more outputs),
    and convs with 1-2 outputs as tap sums (:class:`.fold.TapSumConv`)."""
    from . import fold
    from .split import split_concat_convs

    example = torch.zeros(1, channels, *size)  # (1,C,H,W): the pieces' channel counts
    split = split_concat_convs(fold.fold_batchnorm(model), example, min_outputs=3)
    return fold.tap_sum_small_convs(split)


def onnx_of(model: nn.Module, channels: int, size: tuple[int, int]) -> bytes:
    """:func:`rewrite` of the model as ONNX bytes (exported once per model and process)."""
    from . import export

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


def keep_heap() -> None:
    """Keep freed memory in the process (glibc): no page-fault tax on every forward pass.

    glibc returns large freed blocks to the system (mmap threshold, heap trimming), so each
    forward pass of a fresh process faults its activations in again (~25 % of its CPU time).
    """
    name = ctypes.util.find_library("c")
    if name is None:
        return
    try:
        libc = ctypes.CDLL(name)
        libc.mallopt(-1, 1 << 30)  # M_TRIM_THRESHOLD: trim only above 1 GiB free at the top
        libc.mallopt(-3, 32 << 20)  # M_MMAP_THRESHOLD: blocks up to 32 MiB from the heap
    except (OSError, AttributeError):
        return


def make_engine(
    model: nn.Module,
    channels: int,
    size: tuple[int, int],
    engine: str = "auto",
    precision: str = "fp32",
    device: str | torch.device = "cpu",
    threads: int | None = None,
    streaming: bool = False,
) -> Engine:
    """An engine for ``model`` (checked against eager torch to 1e-4 when fp32).

    ``streaming``: the engine will mostly serve :meth:`Engine.stream` (OpenVINO then also
    compiles a throughput-tuned model for an async queue). Freed memory is kept in the process
    from now on (:func:`keep_heap`).
    """
    where = device if isinstance(device, torch.device) else pick_device(device)
    precision = resolve_precision(precision, where).value
    keep_heap()
    name = pick(engine, where, precision)
    built: Engine
    if name == "torch":
        built = TorchEngine(model, where, precision, threads, (channels, *size))
    elif name == "onnxruntime":
        built = OrtEngine(onnx_of(model, channels, size), threads)
    else:
        from .openvino import OpenVinoEngine

        built = OpenVinoEngine(onnx_of(model, channels, size), precision, threads, streaming)
    if precision == "fp32" and where.type == "cpu":
        diff = max_difference(built, model, channels, size)
        if not diff <= TOLERANCE:  # also refuses NaN (a model with non-finite weights)
            raise ModelError(
                f"the {name} engine disagrees with torch by {diff:.3g} (more than {TOLERANCE:g})",
                hint="use --engine torch",
            )
    return built


def finite(out: np.ndarray, where: str) -> np.ndarray:
    """Refuse a non-finite model output (NaN or inf weights or input) with a clear error."""
    if not np.isfinite(out).all():
        bad = int((~np.isfinite(out)).sum())
        raise ModelError(
            f"the model's output has {bad} non-finite value(s) (NaN or inf) for {where}",
            hint="the weights or the input hold NaN or inf; retrain or check the checkpoint",
        )
    return out
