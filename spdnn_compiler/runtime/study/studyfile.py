"""A study is a file: the specs, the runs and their settings, validated like a spec.

```yaml
name: paper
specs: [../specs/paper/net1.yaml, ...]   # relative to this file
train: {epochs: 8, batch_size: 8, recipe: paper}   # any spdnnc train setting
seeds: [0, 1, 2]
runs:
  - {name: exp1, label: Exp. 1, input: gray+seg, target: post}
ablation: {run: exp2, wide: ../specs/wide/net4_wide.yaml}   # each spec alone, in that run's
                                           # setting, and one network as large as the merged
```

Every mistake is a :class:`SpecError` at ``file:line`` with the line and a caret.

Late imports: the spec parser (:mod:`...spec`) and the validation messages
(:mod:`...validation`) when a study file is read: ``spdnnc experiment``'s options load this
module on start-up (:data:`CLUSTER_PATTERN`), and ``spdnnc --help`` needs neither (~15 ms, 7
modules).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ...errors import Location, SpecError, clip
from ...source import Source, parse_yaml
from ..data.choices import Labels
from ..data.inputs import Inputs
from ..model.config import Schedule, Target, TrainSettings

MAX_STUDY_BYTES = 1024 * 1024
HINT = "see docs/study.md for the study file keys"
Name = Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_\-]{0,39}$")]
Label = Annotated[str, Field(min_length=1, max_length=40)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class RunSpec(_Strict):
    """One experiment: what the network sees and what it learns."""

    name: Name
    label: Label | None = None
    input: Annotated[Inputs, Field(strict=False)] = Inputs.GRAY
    target: Annotated[Target, Field(strict=False)] = Target.POST
    kind: Literal["scratch", "warm"] = "scratch"  # warm: from the specs trained alone first
    seg: Labels | None = None  # gray+seg: the labels (default: the study's)

    @property
    def title(self) -> str:
        """The column title in tables."""
        return self.label or self.name


Seeds = list[Annotated[int, Field(ge=0, le=2**31 - 1)]]


class ComputeMatched(_Strict):
    """The parts trained again, each given the merged model's training FLOPs (docs/study.md).

    ``schedule``: ``study`` trains them under the study's recipe (early stopping may end a
    stretched cosine near its peak lr); ``plateau`` under the plateau schedule (the lr drops
    whenever validation stalls, so it anneals however soon the run stops); ``budget`` under a
    cosine over exactly the FLOP budget with no early stop (patience off). ``parts``: ``all``
    trains every part again; ``best`` only the part with the lowest validation loss of the
    epoch-matched parts (the one the best-part claims compare with: the others cost as much as
    the merged model each and no claim reads them)."""

    seeds: Seeds | None = Field(None, max_length=16)
    max_epochs: int = Field(1000, ge=1, le=100_000)  # the cap of a part's epochs
    schedule: Literal["study", "plateau", "budget"] = "study"
    parts: Literal["all", "best"] = "all"

    def settings(self, train: TrainSettings) -> TrainSettings:
        """The study's ``train:`` settings under this block's schedule."""
        if self.schedule == "plateau":
            return train.overridden(schedule=Schedule.PLATEAU)
        if self.schedule == "budget":
            return train.overridden(schedule=Schedule.COSINE, patience=0)
        return train


ClaimId = Annotated[str, Field(pattern=r"^[a-z][a-z0-9+\-]{0,79}$")]


class Claims(_Strict):
    """The pre-registered family of claims: Holm's adjustment runs within it (docs/study.md)."""

    family: list[ClaimId] = Field(min_length=1, max_length=64)
    effect: float = Field(0.5, gt=0, le=100)  # dB: the smallest effect of interest

    @model_validator(mode="after")
    def _once(self) -> Claims:
        repeated = sorted({c for c in self.family if self.family.count(c) > 1})
        if repeated:
            raise ValueError(f"claims.family lists '{repeated[0]}' more than once")
        return self


class Ablation(_Strict):
    """Train each spec alone in the setting of one run (and, with ``wide``, one single network
    of the merged model's size: matched in parameters and FLOPs, or widened to its parameter
    count; with ``compute_matched``, each part again with the merged model's training FLOPs)."""

    run: Name
    wide: Annotated[str, Field(min_length=1, max_length=4096)] | None = None
    # the widened network's seeds (default: the study's); it costs several merged runs a seed
    wide_seeds: Seeds | None = Field(None, max_length=16)
    compute_matched: ComputeMatched | None = None


class Segmenter(_Strict):
    """The segmentation model of ``seg: predicted``: a spec with one linear output filter per
    class, trained (``--task segmentation``) on the ``--seg-data`` folder."""

    spec: Annotated[str, Field(min_length=1, max_length=4096)]
    epochs: int | None = Field(None, ge=1, le=100_000)  # default: the study's


# A Dask scheduler's address (tcp://HOST:PORT), local[:N] or none: printable ASCII, no spaces.
CLUSTER_PATTERN = r"^[!-~]{1,200}$"
ClusterAddress = Annotated[str, Field(pattern=CLUSTER_PATTERN)]


class Study(_Strict):
    """The whole study file."""

    name: Name
    specs: list[Annotated[str, Field(min_length=1, max_length=4096)]] = Field(
        min_length=1, max_length=64
    )
    runs: list[RunSpec] = Field(min_length=1, max_length=32)
    train: TrainSettings = TrainSettings()
    seeds: Seeds = Field([0], min_length=1, max_length=16)
    ablation: Ablation | None = None
    examples: int = Field(3, ge=0, le=16)
    seg: Labels = "exact"  # the labels gray+seg runs see
    segmenter: Segmenter | None = None
    claims: Claims | None = None  # the pre-registered family (default: every claim, once)
    cluster: ClusterAddress | None = None  # a Dask scheduler for the trainings (cluster.py)

    @model_validator(mode="after")
    def _names(self) -> Study:
        names = [r.name for r in self.runs]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(f"run names must be unique: {', '.join(repeated)} is repeated")
        clash = name_clash(names, "run")
        if clash:
            raise ValueError(clash)
        seg_only = [r.name for r in self.runs if r.seg is not None and r.input != Inputs.GRAY_SEG]
        if seg_only:
            raise ValueError(f"run '{seg_only[0]}': seg: applies to gray+seg runs only")
        if self.segmenter is None and self.predicted:
            raise ValueError(
                "seg: predicted needs a segmenter: block (spec: a segmentation spec such as "
                "../specs/seg/segmenter.yaml), trained on --seg-data"
            )
        if self.ablation and self.ablation.run not in names:
            raise ValueError(f"ablation.run '{self.ablation.run}' is not one of the runs")
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError("seeds must be distinct")
        return self

    def seg_of(self, run: RunSpec) -> Labels:
        """The labels a gray+seg run is fed: its own ``seg:``, else the study's."""
        return run.seg or self.seg

    def quick(self) -> Study:
        """The same study sized to finish in minutes (``--quick``): its first seed, at most
        :data:`QUICK_EPOCHS` epochs for every run, the segmenter and a compute-matched part."""
        train = self.train.model_copy(update={"epochs": min(self.train.epochs, QUICK_EPOCHS)})
        update: dict[str, object] = {"seeds": self.seeds[:1], "train": train}
        if self.segmenter is not None:
            epochs = min(self.segmenter.epochs or QUICK_EPOCHS, QUICK_EPOCHS)
            update["segmenter"] = self.segmenter.model_copy(update={"epochs": epochs})
        if self.ablation is not None:
            matched = self.ablation.compute_matched and self.ablation.compute_matched.model_copy(
                update={"seeds": None, "max_epochs": 2 * QUICK_EPOCHS}
            )
            update["ablation"] = self.ablation.model_copy(
                update={"compute_matched": matched, "wide_seeds": None}
            )
        return self.model_copy(update=update)

    @property
    def predicted(self) -> bool:
        """True when some gray+seg run is fed the segmenter's labels."""
        return any(self.seg_of(r) == "predicted" for r in self.runs if r.input == Inputs.GRAY_SEG)


QUICK_EPOCHS = 2  # --quick: the epochs of every run
QUICK_LIMIT = 64  # --quick: the training samples per epoch (unless --limit says otherwise)

# Names the runner gives its own folders and rows: no run or spec may take one (any case).
RESERVED = frozenset(
    {"warm", "voting", "merged", "parts", "runs", "ablation", "examples", "none", "segmenter"}
)


def name_clash(names: list[str], what: str) -> str | None:
    """Why ``names`` cannot be used as folder names, or None: a reserved name, or two that
    differ only in case."""
    for name in names:
        if name.lower() in RESERVED:
            reserved = ", ".join(sorted(RESERVED))
            return f"{what} name '{name}' is one of the runner's own names ({reserved})"
    seen: dict[str, int] = {}
    for i, name in enumerate(names):
        first = seen.setdefault(name.lower(), i)
        if first != i:
            other = names[first]
            if other == name:
                return f"{what} name '{name}' is used twice"
            return f"{what} names '{other}' and '{name}' differ only in case"
    return None


def spec_names(study: Study, base: Path, source: Source) -> list[str]:
    """The ``name:`` of each spec file (what the ablation and the warm start are keyed by)."""
    names = []
    files: list[tuple[str, tuple[str | int, ...]]] = [
        (s, ("specs", i)) for i, s in enumerate(study.specs)
    ]
    if study.ablation is not None and study.ablation.wide is not None:
        files.append((study.ablation.wide, ("ablation", "wide")))
    if study.segmenter is not None:  # checked to exist and parse; not a part of the model
        _check_spec(base, study.segmenter.spec, source.locate(("segmenter", "spec")))
    for spec, loc in files:
        names.append(_check_spec(base, spec, source.locate(loc)))
    clash = name_clash(names, "spec") or name_clash(
        names + [r.name for r in study.runs], "spec and run"
    )
    if clash:
        raise SpecError(clash, source.locate(("specs",)), hint="rename the spec's name: key")
    return names


def _check_spec(base: Path, spec: str, where: Location) -> str:
    """The ``name:`` of a spec file of the study (a located SpecError when it is missing,
    too large or not a spec)."""
    from ...spec import parse_spec

    path = base / spec
    if path.suffix.lower() not in (".yaml", ".yml"):  # never parse (and echo) another file
        hint = "a spec is a YAML file (NAME.yaml), relative to the study file"
        raise SpecError(f"not a spec file (*.yaml): {clip(spec, 200)}", where, hint=hint)
    if not path.is_file():
        hint = "spec paths are relative to the study file"
        raise SpecError(f"spec file not found: {spec[:200]}", where, hint=hint)
    if path.stat().st_size > MAX_STUDY_BYTES:
        raise SpecError("the spec file is larger than 1 MB", where)
    return parse_spec(path.read_text(encoding="utf-8"), str(path)).name


def _error(exc: ValidationError, source: Source) -> SpecError:
    """pydantic's first error as a located SpecError (the one translation, with a close-match
    suggestion for an unknown key)."""
    from ...validation import validation_error

    error = validation_error(exc, Study, source.locate, hint=lambda *_: HINT)
    assert isinstance(error, SpecError)
    return error


def read_study(path: str | Path) -> tuple[Study, Path, list[str], str | None]:
    """A validated study file, its folder, the ``name:`` of each of its specs and that of the
    ablation's widened network (None without one)."""
    file = Path(path)
    if not file.is_file():
        raise SpecError(
            "study file not found", Location(str(file)), hint="e.g. experiments/paper.yaml"
        )
    if file.stat().st_size > MAX_STUDY_BYTES:
        raise SpecError("the study file is larger than 1 MB", Location(str(file)))
    try:
        text = file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"cannot read the study file: {exc}", Location(str(file))) from None
    source = parse_yaml(text, str(file))
    if not isinstance(source.data, dict):
        raise SpecError(
            "a study file is a mapping (name:, specs:, runs:, ...)",
            Location(str(file), 1, 1, text.splitlines()[0] if text else None),
        )
    try:
        study = Study.model_validate(source.data)
    except ValidationError as exc:
        raise _error(exc, source) from None
    base = file.parent
    names = spec_names(study, base, source)
    count = len(study.specs)
    return study, base, names[:count], (names[count] if len(names) > count else None)
