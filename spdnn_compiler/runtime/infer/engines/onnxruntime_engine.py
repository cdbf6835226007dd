"""The ONNX Runtime engine: the rewritten model exported to ONNX, on the CPU, fp32."""

from __future__ import annotations

from typing import Any

import numpy as np
from torch import nn

from .. import export
from .base import Engine
from .common import Target, onnx_of


class OrtEngine(Engine):
    """ONNX Runtime on the CPU: every graph optimisation, sequential execution."""

    name = "onnxruntime"

    def __init__(self, onnx: bytes, threads: int | None) -> None:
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


def build(model: nn.Module, target: Target) -> Engine:
    """The registry's constructor (:data:`..engines.ENGINES`)."""
    return OrtEngine(onnx_of(model, target.channels, target.size), target.threads)
