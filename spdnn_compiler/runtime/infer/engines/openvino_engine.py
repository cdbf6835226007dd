"""The OpenVINO engine: the exported ONNX model compiled for the CPU plugin.

Settings are stated, not left to defaults: ``INFERENCE_PRECISION_HINT`` is ``f32`` for fp32
(OpenVINO's default on an AMX or AVX-512 BF16 CPU is bf16) or ``bf16``;
``INFERENCE_NUM_THREADS`` is the thread count when one is given; single batches use the
``LATENCY`` hint on a model reshaped to that batch (one compiled model per batch size, since a
static shape is faster than a dynamic one); streams (folders, videos) go through an
``AsyncInferQueue`` of a ``THROUGHPUT``-hinted model, so reading and writing overlap inference.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np
from torch import nn

from ....errors import ModelError
from .base import Engine, K
from .common import Target, onnx_of


def _core() -> Any:
    try:
        import openvino as ov  # late: optional (the openvino extra)
    except ImportError:
        raise ModelError(
            "OpenVINO is not installed", hint="pip install 'spdnn-compiler[openvino]'"
        ) from None
    return ov


class OpenVinoEngine(Engine):
    """OpenVINO on the CPU, f32 (explicit) or bf16."""

    name = "openvino"

    def __init__(
        self, onnx: bytes, precision: str, threads: int | None, streaming: bool = False
    ) -> None:
        super().__init__(precision, threads)
        ov = _core()
        self.ov = ov
        self.core = ov.Core()
        try:
            self.model = self.core.read_model(onnx, b"")
        except Exception as exc:  # OpenVINO's own exception types
            raise ModelError(f"OpenVINO cannot read the model: {exc}"[:400]) from None
        self.compiled: dict[int, Any] = {}  # batch size -> (compiled model, infer request)
        self.requests: dict[int, Any] = {}
        self.streaming = streaming

    def config(self, hint: str) -> dict[str, Any]:
        """The compile properties for a performance hint (LATENCY or THROUGHPUT)."""
        props: dict[str, Any] = {
            "INFERENCE_PRECISION_HINT": "bf16" if self.precision == "bf16" else "f32",
            "PERFORMANCE_HINT": hint,
        }
        if self.threads is not None:
            props["INFERENCE_NUM_THREADS"] = self.threads
        return props

    def _compile(self, batch: int, hint: str) -> Any:
        model = self.model.clone()
        shape = list(model.input(0).get_partial_shape())
        model.reshape([batch, *(int(str(d)) for d in shape[1:])])
        try:
            return self.core.compile_model(model, "CPU", self.config(hint))
        except Exception as exc:  # OpenVINO's own exception types
            raise ModelError(f"OpenVINO cannot compile the model: {exc}"[:400]) from None

    def request(self, batch: int) -> Any:
        """The infer request of the LATENCY model for this batch size (compiled once)."""
        if batch not in self.requests:
            self.compiled[batch] = self._compile(batch, "LATENCY")
            self.requests[batch] = self.compiled[batch].create_infer_request()
        return self.requests[batch]

    def run(self, x: np.ndarray) -> np.ndarray:
        result = self.request(x.shape[0]).infer({0: x})
        return np.array(result[0], dtype=np.float32, copy=True)  # (N,1,H,W)

    def stream(self, items: Iterable[tuple[K, np.ndarray]]) -> Iterator[tuple[K, np.ndarray]]:
        """An async queue: up to the plugin's optimal number of requests in flight, in order."""
        source = iter(items)
        first = next(source, None)
        if first is None:
            return
        compiled = self._compile(first[1].shape[0], "THROUGHPUT")
        jobs = max(1, int(compiled.get_property("OPTIMAL_NUMBER_OF_INFER_REQUESTS")))
        queue = self.ov.AsyncInferQueue(compiled, jobs)
        done: dict[int, np.ndarray] = {}
        keys: list[K] = []

        def finished(request: Any, index: int) -> None:
            done[index] = np.array(request.get_output_tensor(0).data, np.float32, copy=True)

        queue.set_callback(finished)
        emitted = 0
        for key, x in _chain(first, source):
            keys.append(key)
            queue.start_async({0: np.ascontiguousarray(x, np.float32)}, len(keys) - 1)
            while emitted in done:
                yield keys[emitted], done.pop(emitted)
                emitted += 1
        queue.wait_all()
        while emitted < len(keys):
            yield keys[emitted], done.pop(emitted)
            emitted += 1

    def settings(self) -> dict[str, Any]:
        return {
            **super().settings(),
            "version": self.ov.__version__,
            "properties": self.config("LATENCY"),
            "stream_properties": self.config("THROUGHPUT"),
            "static_batch": True,
        }


def _chain(first: tuple[K, np.ndarray], rest: Iterator[tuple[K, np.ndarray]]) -> Iterator[Any]:
    yield first
    yield from rest


def build(model: nn.Module, target: Target) -> Engine:
    """The registry's constructor (:data:`..engines.ENGINES`)."""
    onnx = onnx_of(model, target.channels, target.size, target.key)
    return OpenVinoEngine(onnx, target.precision, target.threads, target.streaming)
