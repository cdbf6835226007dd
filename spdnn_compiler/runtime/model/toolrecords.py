"""The measured records the repository's tools commit under ``results/``, each declared once:
:class:`SweepRecord` (``results/sweep/{sweep,losses}.json``, by ``tools/recipe_sweep.py``),
:class:`TrainLedger` (``results/bench/train_ledger*.json``, by ``benchmarks/train_speed.py``),
:class:`StepProfile` (``results/bench/step_profile*.json``, by ``benchmarks/step_profile.py``)
and :class:`TrainSpeedRecord` (``results/bench/train_speed*.json``, the samples-per-second
records of the earlier ``benchmarks/train_speed.py``). ``tools/readme_figures.py`` renders the
documents' figures from them.

Each writes its file as it always was (one-space indent, keys in the order declared here), so
a record read and written again is the same bytes.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, ClassVar, TypeVar

from pydantic import BaseModel, ConfigDict, Field

from .config import Precision
from .records import read_json_record
from .shiprecord import Metrics

MAX_BYTES = 1024 * 1024
Count = Annotated[int, Field(ge=0, le=10**12)]
Seconds = Annotated[float, Field(ge=0)]
R = TypeVar("R", bound="ToolRecord")
COLUMNS = (("psnr", ".2f"), ("ssim", ".3f"), ("a1", ".3f"), ("abs_rel", ".3f"))  # sweep tables


class ToolRecord(BaseModel):
    """A committed result: every key declared, none unknown, no NaN or infinity."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    WHAT: ClassVar[str] = "result record"  # what messages call the file

    def text(self) -> str:
        """The file's text: one-space indent, the keys given in their declared order."""
        body = self.model_dump(mode="json", exclude_unset=True)
        return json.dumps(body, indent=1) + "\n"

    @classmethod
    def read(cls: type[R], path: Path) -> R:
        """The record at ``path``, read bounded and validated (a located ModelError if not)."""
        return read_json_record(cls, path, cls.WHAT, MAX_BYTES)


class SweepResult(ToolRecord):
    """One candidate of a sweep: its training (best epoch, the epoch it converged at, time,
    precision, step-log lines) and its best checkpoint's test metrics (exact truth)."""

    recipe: str
    arguments: list[str]
    best_epoch: Count
    converged_at: Count | None
    seconds: Seconds
    test: Metrics
    steps_logged: Count
    precision: Precision

    def cells(self) -> str:
        """Its test PSNR, SSIM, delta<1.25 and Abs Rel as Markdown table cells ("–": none)."""
        shown = ("–" if (v := self.test.get(k)) is None else format(v, f) for k, f in COLUMNS)
        return " | ".join(shown)


class SweepRecord(ToolRecord):
    """``results/sweep/*.json``: the candidates, all trained on the same ``limit`` samples for
    ``epochs`` epochs, and the command that made the file."""

    WHAT = "sweep record"

    data: str
    limit: Count
    epochs: Count
    command: str
    results: list[SweepResult]


class LedgerRow(ToolRecord):
    """One training path of the throughput ledger: rates per model and in all (best and
    median), GFLOP/s, and the fraction of the matmul rate."""

    models: Count
    samples_per_s_per_model: float
    samples_per_s_per_model_median: float
    model_samples_per_s: float
    model_samples_per_s_median: float
    gflops: float
    fraction_of_matmul: float
    fraction_of_matmul_median: float


class TrainLedger(ToolRecord):
    """``results/bench/train_ledger*.json``: each path's :class:`LedgerRow` (by its name:
    ``before``, ``fp32``, ``fp32 seeds 4``, ``step fp32``...), the matmul rates it is measured
    against, and the machine, load and command."""

    WHAT = "training ledger"

    paths: dict[str, LedgerRow]
    matmul_gflops: Annotated[list[float], Field(min_length=1)]
    forward_flops_per_sample: Count
    threads: Count
    load_before: float
    load_after: float
    batch_size: Count
    limit: Count
    rounds: Count
    command: str
    cpu: str


class TrainSpeedRecord(ToolRecord):
    """``results/bench/train_speed*.json``: training samples/s by path (``before`` among
    them), the warm-up epoch's seconds where measured, and the machine, load and command."""

    WHAT = "training-speed record"

    rates: dict[str, float]
    warmup_seconds: dict[str, Seconds] = Field(default_factory=dict)
    threads: Count
    load_before: float
    load_after: float
    batch_size: Count
    epochs: Count
    data: str
    command: str
    cpu: str | None = None


class StepTiming(ToolRecord):
    """Seconds of one thing, best and median over the rounds; ``share``: the median's share of
    the step's median, where it is a part of the step."""

    best_s: Seconds
    median_s: Seconds
    share: float | None = None


class StepOp(ToolRecord):
    """One op of the profiled step (or the copies one op made): calls, self CPU seconds and
    their share of the step's self CPU time."""

    name: str
    calls: Count
    self_s: Seconds
    share: float


class Lever(ToolRecord):
    """A variant of the step timed in the same rounds as the default: its step, its speed-up
    over the default (> 1: faster; best over best, median over median), its best's fraction of
    the matmul rate, and whether its weights after the warm-up equal the default's bit for bit
    (else the largest difference)."""

    step: StepTiming
    speedup_best: float
    speedup_median: float
    fraction_of_matmul: float
    identical_weights: bool
    max_weight_difference: float


class FaultRow(ToolRecord):
    """Child processes' minor page faults per step (median) and steps, under ``env``."""

    env: dict[str, str]
    faults_per_step: float
    step: StepTiming


class StepProfile(ToolRecord):
    """``results/bench/step_profile*.json``: where one training step's time goes (phases, top
    ops, the copies by the op that made them, the census of conversions, host syncs and
    non-channels-last convolutions), the kernels' ceiling (the model's ``convs`` convolutions
    alone, forward and backward, summed; their forward alone) and the step's fraction of it, the
    levers and page faults, the matmul rates, and the machine, load and command."""

    WHAT = "step profile"

    phases: dict[str, StepTiming]
    step: StepTiming
    ssim_term: StepTiming
    samples_per_s: float
    gflops: float
    fraction_of_matmul: float
    top_ops: list[StepOp]
    copies: list[StepOp]
    census: dict[str, Count]
    convs: Count
    ceiling: StepTiming
    ceiling_forward: StepTiming
    fraction_of_ceiling: float
    levers: dict[str, Lever]
    faults: dict[str, FaultRow]
    bf16_skipped: str | None
    matmul_gflops: Annotated[list[float], Field(min_length=1)]
    forward_flops_per_sample: Count
    threads: Count
    batch_size: Count
    rounds: Count
    load_before: float
    load_after: float
    command: str
    cpu: str

    def ceiling_samples_per_s(self) -> float:
        """The kernels' own training rate: a batch over the ceiling's best seconds."""
        return self.batch_size / self.ceiling.best_s
