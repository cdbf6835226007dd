"""The benchmark's records, typed: what one timed thing measured, the run's context, the goals.

A record's JSON (``spdnnc bench --json``) has its fields in the order declared here, without
those that do not apply (None): ``models`` and the training rates outside training records,
``max_abs_diff`` on eager. Light to import (pydantic only).
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class Frozen(BaseModel):
    """A record: immutable, no fields but its own."""

    model_config = ConfigDict(frozen=True, extra="forbid")


class Timing(Frozen):
    """What is fixed before a thing is timed."""

    backend: str
    precision: str
    batch: int
    models: int | None = None  # training: K models stepped in turn
    settings: dict[str, Any] = Field(default_factory=dict)  # the engine's (engines' own data)
    max_abs_diff: float | None = None  # rewritten backends: to eager


class BenchRecord(Timing):
    """One backend x precision x batch: best, median and worst time, rates, fraction of matmul.

    ``fps`` and ``gflops`` are the best repeat's (``_median`` beside them); ``fraction_of_matmul``
    divides by the best-of matmul rate. A training record's fps is per model (K models stepped
    in turn, as ``spdnnc train --seeds K``): ``train_samples_per_s`` the same, and
    ``model_samples_per_s`` K times it; its GFLOP/s count all K (a step: 3 x the forward FLOPs).
    """

    threads: int
    size: str
    seconds: float
    seconds_median: float
    seconds_max: float
    spread: float
    fps: float
    fps_median: float
    seconds_per_megapixel: float
    gflops: float
    gflops_median: float
    matmul_gflops: float
    fraction_of_matmul: float
    fraction_of_matmul_median: float
    train_samples_per_s: float | None = None  # per model
    model_samples_per_s: float | None = None  # all K models

    @property
    def label(self) -> str:
        """``eager fp32 batch 1``: the record in a log line or a warning."""
        return f"{self.backend} {self.precision} batch {self.batch}"

    def to_json(self) -> dict[str, Any]:
        """The record in ``--json``: its fields in order, those that do not apply left out."""
        return {k: v for k, v in self.model_dump().items() if v is not None}


class MatmulRate(Frozen):
    """The float32 matmul timed beside every record: the denominator."""

    size: int
    best_gflops: float
    median_gflops: float
    spread: float


class CpuInfo(Frozen):
    """The CPU's model name, logical CPU count and vector/matrix flags."""

    model: str
    logical_cpus: int | None
    flags: list[str]


class Goal(Frozen):
    """One precision's goal at batch 1 and the best engine's fraction of matmul."""

    backend: str
    fraction_of_matmul: float
    goal: float
    met: bool


class BenchMeta(Frozen):
    """What a benchmark ran on and how."""

    clock: str
    threads: int
    size: str
    flops_per_sample: int
    repeats: int
    warmup: int
    malloc: str
    matmul: MatmulRate
    load_before: float
    load_after: float
    cpu: CpuInfo
    versions: dict[str, str | None]
    goals: dict[str, Goal] = Field(default_factory=dict)  # by precision
