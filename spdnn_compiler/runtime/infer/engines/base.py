"""The engine interface: a float32 batch (N,C,H,W) in [0, 1] in, depth / 80 m (N,1,H,W) out.

Implementations: one module each in this package, named in its registry (:data:`.ENGINES`).
So is the helper an engine's callers need (:func:`finite`); the allocator setting they start
with is :func:`...allocator.tune_allocator`. Nothing
here imports torch, so ``predict`` on ONNX Runtime or OpenVINO never loads it.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

import numpy as np

from ....errors import ModelError

K = TypeVar("K")


class Engine:
    """One way of running a depth model; subclasses define :meth:`run`."""

    name = "engine"

    def __init__(self, precision: str, threads: int | None) -> None:
        self.precision = precision
        self.threads = threads

    def run(self, x: np.ndarray) -> np.ndarray:
        """(N,C,H,W) float32 -> (N,1,H,W) float32."""
        raise NotImplementedError

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.run(np.ascontiguousarray(x, dtype=np.float32))

    def stream(self, items: Iterable[tuple[K, np.ndarray]]) -> Iterator[tuple[K, np.ndarray]]:
        """Outputs of a stream of (key, batch), in order (engines may overlap them)."""
        for key, x in items:
            yield key, self(x)

    def settings(self) -> dict[str, Any]:
        """What the engine was told (for the bench's JSON)."""
        return {"engine": self.name, "precision": self.precision, "threads": self.threads}


def finite(out: np.ndarray, where: str) -> np.ndarray:
    """Refuse a non-finite model output (NaN or inf weights or input) with a clear error."""
    if not np.isfinite(out).all():
        bad = int((~np.isfinite(out)).sum())
        raise ModelError(
            f"the model's output has {bad} non-finite value(s) (NaN or inf) for {where}",
            hint="the weights or the input hold NaN or inf; retrain or check the checkpoint",
        )
    return out
