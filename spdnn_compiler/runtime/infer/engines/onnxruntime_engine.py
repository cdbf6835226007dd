"""The ONNX Runtime engine: the rewritten model exported to ONNX, on the CPU, fp32.

An engine built for a job (predict's stream, or a known number of images: eval) lets its idle
threads sleep rather than spin, since the job's reading, writing and scoring share the cores;
one built for neither (bench's loop of passes) spins. Measured on the 2-core AMD EPYC (AVX2),
paper-gray, 2 threads, background runs paused: predict of 50 photos 8.1-8.4 s wall (spinning
9.0-9.4 s), eval of 210 synth images 6.9-7.4 s (spinning 7.8-8.2 s); a loop of batch-1 passes
9.9-10.1 ms a pass (spinning 9.6 ms)."""

from __future__ import annotations

from typing import Any

import numpy as np
from torch import nn

from .. import export
from .base import Engine
from .common import Target, onnx_of


class OrtEngine(Engine):
    """ONNX Runtime on the CPU: every graph optimisation, sequential execution; idle threads
    spin unless ``spin`` is False."""

    name = "onnxruntime"

    def __init__(self, onnx: bytes, threads: int | None, spin: bool = True) -> None:
        super().__init__("fp32", threads)
        self.spin = spin
        self.session = export.ort_session(onnx, threads, spin)
        self.input = self.session.get_inputs()[0].name

    def run(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(self.session.run(None, {self.input: x})[0])

    def settings(self) -> dict[str, Any]:
        return {
            **super().settings(),
            "graph_optimization_level": "ORT_ENABLE_ALL",
            "execution_mode": "ORT_SEQUENTIAL",
            "allow_spinning": self.spin,
        }


def build(model: nn.Module, target: Target) -> Engine:
    """The registry's constructor (:data:`..engines.ENGINES`)."""
    onnx = onnx_of(model, target.channels, target.size, target.key)
    job = target.streaming or target.images is not None
    return OrtEngine(onnx, target.threads, spin=not job)
