"""The typed results of a study: ``results.json``, written by the runner, read by the tables and the
report alike, validated once (:func:`.resultsfile.read_results`).

Every method compared (a run of the study, a part of the ablation, a baseline) is a
:class:`Method` whose ``seeds`` hold, per seed, the mean metrics and the per-image metrics
against each truth; a deterministic method (a prior, stereo matching) has the one key
:data:`NO_SEED`. Mean and standard deviation over seeds are computed here and only here
(:func:`mean_std`, :meth:`Method.summary`). Paths are relative to the study folder.
"""

from __future__ import annotations

import json
import math
import statistics
from enum import Enum
from pathlib import Path, PurePosixPath
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    computed_field,
    model_validator,
)

from ..data.choices import Labels, Split
from ..infer.evaluate import TRUTHS
from ..infer.metrics import METRIC_KEYS
from ..model.config import RECIPES, Recipe
from ..model.records import EpochRow, Scores
from .provenance import Scalar, StudySettings, Versions
from .stamp import Stamp

FORMAT, VERSION = "spdnnc-study", 3
READABLE = (2, 3)  # version 2: no seed-level claims fields, no family (read with defaults)
RESULTS = "results.json"
MAX_RESULTS_BYTES = 64 << 20
NO_SEED = "none"  # the one "seed" of a deterministic method
Truth = Literal["exact", "lidar", "stereo"]
Verdict = Literal["held", "not established", "underpowered", "contradicted", "skipped"]
Metrics = dict[str, float | None]
Count = Annotated[int, Field(ge=0, le=10**15)]
Seconds = Annotated[float, Field(ge=0, le=10**9)]
Text = Annotated[str, Field(max_length=10_000)]
Probability = Annotated[float, Field(ge=0, le=1)]


def _metrics(value: dict[str, float | None]) -> dict[str, float | None]:
    """Every METRIC_KEY (None where missing); an unknown key is an error."""
    unknown = sorted(set(value) - set(METRIC_KEYS))
    if unknown:
        raise ValueError(f"unknown metric {unknown[0][:40]!r}")
    return {k: value.get(k) for k in METRIC_KEYS}


def _relative(value: str) -> str:
    """A path inside the study folder: relative, forward slashes, no ``..``."""
    path = PurePosixPath(value)
    if not value or path.is_absolute() or ".." in path.parts or "\\" in value or ":" in value:
        raise ValueError("must be a path relative to the study folder, without '..'")
    return value


MetricValues = Annotated[
    dict[str, Annotated[float, Field(allow_inf_nan=False)] | None], AfterValidator(_metrics)
]
RelPath = Annotated[str, Field(max_length=1024), AfterValidator(_relative)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def mean_std(rows: list[Metrics]) -> tuple[Metrics, Metrics]:
    """Per-key mean and sample standard deviation over rows (std None with fewer than two)."""
    mean: Metrics = {}
    std: Metrics = {}
    for key in METRIC_KEYS:
        values = [float(v) for r in rows if (v := r.get(key)) is not None]
        mean[key] = statistics.fmean(values) if values else None
        std[key] = statistics.stdev(values) if len(values) > 1 else None
    return mean, std


class Training(_Model):
    """How one (method, seed) was trained: its folder, history and what it was trained from."""

    dir: RelPath
    history: list[EpochRow] = Field(max_length=100_000)
    train_seconds: Seconds
    samples_per_s: float
    converged: bool = False
    best_epoch: Count = 0
    epochs: Count = 0  # the epochs the run was asked for
    samples: Count = 0  # training samples per epoch
    stamp: Stamp = Field(default_factory=Stamp)  # settings, data, model (and a warm start's init)

    def setting(self, key: str) -> str | None:
        """One text field of the settings the run trained with (its stamp), else None."""
        value = self.stamp.settings_values().get(key)
        return value if isinstance(value, str) else None

    def lr_at_stop(self) -> tuple[float, float] | None:
        """The learning rate of the last epoch run and the run's peak lr (None: not recorded)."""
        rates = [r.lr for r in self.history if r.lr is not None]
        return (rates[-1], max(rates)) if rates else None


class SeedResult(_Model):
    """One seed of a method: mean metrics and per-image metrics against each truth."""

    eval: dict[Truth, MetricValues]
    per_image: dict[Truth, dict[Annotated[str, Field(max_length=256)], MetricValues]] = Field(
        default_factory=dict
    )
    training: Training | None = None


class Method(_Model):
    """A model or a baseline compared in the tables."""

    label: Annotated[str, Field(max_length=200)]
    kind: Literal["scratch", "warm", "part", "compute", "wide", "voting", "prior", "stereo"]
    input: Literal["gray", "gray+seg"] | None = None
    seg: Labels | None = None  # gray+seg: the labels it was fed
    target: Literal["post", "raw", "exact", "lidar"] | None = None
    parameters: Count | None = None
    flops: Count | None = None  # per sample, forward
    coverage: Annotated[float, Field(ge=0, le=1)] | None = None  # share of pixels scored
    seeds: dict[Annotated[str, Field(max_length=20)], SeedResult] = Field(max_length=64)

    @model_validator(mode="before")
    @classmethod
    def _derived(cls, data: Any) -> Any:
        """The summary is derived from the seeds: it is written, never read back."""
        if isinstance(data, dict):
            data = {k: v for k, v in data.items() if k != "summary"}
        return data

    def mean(self, truth: str) -> Metrics:
        """Mean metrics over the seeds against ``truth``."""
        return mean_std([s.eval[truth] for s in self.seeds.values() if truth in s.eval])[0]

    def std(self, truth: str) -> Metrics | None:
        """Standard deviation over the seeds (None for one seed)."""
        rows = [s.eval[truth] for s in self.seeds.values() if truth in s.eval]
        return mean_std(rows)[1] if len(rows) > 1 else None

    @computed_field  # type: ignore[prop-decorator]
    @property
    def summary(self) -> dict[str, dict[str, Metrics | None]]:
        """Mean and std per truth, for readers of the JSON (derived, not read back)."""
        return {t: {"mean": self.mean(t), "std": self.std(t)} for t in TRUTHS}

    def trainings(self) -> list[Training]:
        """The training record of every seed that has one."""
        return [s.training for s in self.seeds.values() if s.training is not None]


class StepTime(_Model):
    """One training step of the merged model against the parts' steps on the same batch."""

    merged_seconds: Seconds
    separate_seconds: Seconds
    ratio: float
    per_network: dict[str, Seconds]
    batch: Count
    repeats: Count


class WarmCost(_Model):
    """What the warm start cost in all, the parts' training included."""

    parts_seconds: Seconds
    merged_seconds: Seconds
    parts_train_flops: float
    merged_train_flops: float
    scratch_train_flops: float
    scratch_seconds: Seconds
    epochs_to_scratch_best: dict[str, int | None]


class Ablation(_Model):
    """Each spec alone in one run's setting, beside the merged model; voting and warm start."""

    setting: str
    networks: dict[str, Method]
    wide: Method | None = None  # one network widened to the merged model's parameter count
    voting: Method | None = None
    warm: Method | None = None
    warm_cost: WarmCost | None = None
    step_time: StepTime | None = None
    # Each part given the merged model's training FLOPs (kind "compute"), by spec name; the
    # epochs each was given per seed.
    compute: dict[str, Method] = Field(default_factory=dict)
    compute_epochs: dict[str, dict[str, Count]] = Field(default_factory=dict)


class Example(_Model):
    """One test image drawn in the report: input, truth, stereo, each run's prediction."""

    name: Annotated[str, Field(max_length=256)]
    input: RelPath
    truth: RelPath
    stereo: RelPath
    predictions: dict[str, RelPath]


class Speed(_Model):
    """Inference of the merged model (eager, batch 1) and SGBM's time."""

    model_seconds_per_megapixel: float
    model_fps: float
    backend: str
    threads: Count
    sgbm_seconds_per_megapixel: float | None = None


class Claim(_Model):
    """One claim of the paper tested as a paired comparison, the seed the unit (docs/study.md)."""

    id: str
    title: str
    paper: Text  # the paper's wording
    a: str  # the method claimed better (or comparable)
    b: str
    metric: str
    truth: Truth
    kind: Literal["better", "comparable"]
    margin: float = 0.0  # "comparable": the band |difference| <= margin
    verdict: Verdict
    difference: float | None = None  # mean of a - b, positive in the claimed direction
    low: float | None = None  # 95 % hierarchical bootstrap interval (seeds, then images)
    high: float | None = None
    p_value: Probability | None = None  # crossed random-effects t-test of a - b = 0, two-sided
    p_within: Probability | None = None  # "comparable": the equivalence test (TOST) of the band
    p_beyond: Probability | None = None  # "comparable": the test of a gap beyond the band
    seeds: Count = 0
    images: Count = 0
    reason: Text = ""  # why it was skipped, or a note
    # version 3: the seed-level analysis (absent from version 2 files: None)
    se: float | None = None  # standard error of the difference (seeds and images random)
    df: float | None = None  # its Satterthwaite degrees of freedom
    seed_share: Probability | None = None  # share of the difference's variance from the seeds
    p_holm: Probability | None = None  # the deciding p, Holm-adjusted within the family
    p_seeds: Probability | None = None  # exact sign-flip test over the seeds' mean differences
    p_seeds_resamples: Count | None = None  # None: exact; else the Monte Carlo resamples
    mde: float | None = None  # minimum detectable effect (or margin) at 80 % power
    effect: float | None = None  # the smallest effect of interest (the margin if comparable)
    family: bool = True  # pre-registered in the study file (or the default family)
    paper_figure: Text = ""  # the paper's number for the claim, or why it has none
    why_differs: Text = ""  # one line on why ours differs from the paper's


class FamilyUsed(_Model):
    """The family the claims were decided within: Holm's adjustment runs within ``ids`` (in
    order; None: every claim the study could test, each once) and ``effect`` is the smallest
    effect of interest in dB; ``study_file`` is the file ``analyse --study`` read it from (as
    given, its name if absolute), None: the study file these results hold (``study_yaml``)."""

    ids: list[str] | None
    effect: Annotated[float, Field(gt=0)]
    study_file: str | None = None


class SegmenterInfo(_Model):
    """The segmentation model of ``seg: predicted``: its data (scenes disjoint from the depth
    data's), cost, training and scores (per-class IoU, mIoU, pixel accuracy)."""

    label: Annotated[str, Field(max_length=200)]
    data: Annotated[str, Field(max_length=256)]  # the segmenter's data folder (its name)
    train: Count
    val: Count
    test: Count
    parameters: Count
    flops: Count
    training: Training
    own_test: Scores | None  # on its own data's test split
    depth_data: dict[Split, Scores | None]  # its labels, per split


class DataInfo(_Model):
    """The data folder: its name, fingerprint, split sizes and the model's input size."""

    name: str
    fingerprint: str
    size: tuple[int, int]
    train: Count
    val: Count
    test: Count


class ModelInfo(_Model):
    """The merged model's cost and its contracted graph (SVG, when drawable)."""

    parameters: Count
    flops: Count
    contracted_svg: RelPath | None
    specs: list[str]
    sha256: str = ""


class StudyResults(_Model):
    """The whole ``results.json``."""

    format: Literal["spdnnc-study"]
    version: Literal[2, 3]
    study: Annotated[str, Field(max_length=200)]
    study_file: str
    study_yaml: Annotated[str, Field(max_length=1 << 20)]
    settings: StudySettings
    versions: Versions
    data: DataInfo
    model: ModelInfo
    seg: Labels = "exact"
    segmenter: SegmenterInfo | None = None  # seg: predicted
    runs: dict[str, Method] = Field(min_length=1)
    run_order: list[Annotated[str, Field(max_length=200)]] = Field([], max_length=32)  # as studied
    baselines: dict[str, Method]
    best: str
    speed: Speed | None = None
    examples: list[Example] = Field(default_factory=list, max_length=64)
    ablation: Ablation | None = None
    claims: list[Claim] = Field(default_factory=list)
    family: FamilyUsed | None = None  # the claims' family (None: written before it was kept)
    seconds: Seconds = 0.0

    @model_validator(mode="before")
    @classmethod
    def _in_run_order(cls, data: Any) -> Any:
        """``runs`` in the study file's order (the file itself sorts its keys)."""
        if not isinstance(data, dict):
            return data
        runs, order = data.get("runs"), data.get("run_order")
        if not (isinstance(runs, dict) and isinstance(order, list)):
            return data
        if all(isinstance(k, str) for k in order) and set(order) == set(runs):
            data = {**data, "runs": {k: runs[k] for k in order}}
        return data

    @model_validator(mode="after")
    def _best_is_a_run(self) -> StudyResults:
        if self.best not in self.runs:
            raise ValueError(f"best: '{self.best[:40]}' is not one of the runs")
        if self.run_order and set(self.run_order) != set(self.runs):
            raise ValueError("run_order: not the names of the runs")
        return self

    def resolved_settings(self) -> dict[str, Scalar | list[int]]:
        """``settings`` with each field the study left unset (None) shown as its recipe's value."""
        try:
            preset = RECIPES[Recipe(str(self.settings.recipe))]
        except ValueError:  # an unknown recipe: leave the fields as stored
            preset = {}

        def shown(key: str, value: Scalar | list[int]) -> Scalar | list[int]:
            if value is not None or key not in preset:
                return value
            given = preset[key]
            return given.value if isinstance(given, Enum) else given

        return {k: shown(k, v) for k, v in self.settings.listing().items()}

    def to_json(self) -> str:
        """The file's text (sorted keys, no NaN)."""
        return json.dumps(self.model_dump(mode="json"), indent=1, sort_keys=True) + "\n"


def stored_name(path: str) -> str:
    """A file as results.json names it: as given when relative, else its name (no absolute
    path is stored)."""
    return path if not Path(path).is_absolute() else Path(path).name


def finite(value: float | None) -> float | None:
    """A value if it is a finite number, else None."""
    return value if value is not None and math.isfinite(value) else None
