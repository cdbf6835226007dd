"""The one declaration of every training setting.

:class:`TrainSettings` holds what a study's ``train:`` block may set (the optimisation recipe);
:class:`TrainConfig` adds what one run needs (data, run folder, model, input, target, seed,
device). The command-line options of ``spdnnc train`` and the overrides of ``spdnnc experiment
run`` are made from these fields (:mod:`..options`), ``config.json`` and every checkpoint store
``TrainConfig.model_dump(mode="json")``, and :func:`resume_conflicts` is the one rule for what a
resumed run may change.

Recipes: a field left unset (None) takes its value from the chosen recipe (:data:`RECIPES`), so
``--recipe paper`` gives the paper's SGD and ``--recipe paper --lr 0.005`` changes only the lr.
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from ..data.inputs import Augment, Inputs


class Target(StrEnum):
    """What the network learns: post-processed or raw stereo depth, exact or LIDAR-like depth."""

    POST = "post"
    RAW = "raw"
    EXACT = "exact"
    LIDAR = "lidar"


class Task(StrEnum):
    """What the network predicts: depth (1 sigmoid output), or class ids (one logit per class)."""

    DEPTH = "depth"
    SEGMENTATION = "segmentation"


class Optimizer(StrEnum):
    """SGD (Nesterov when momentum > 0) or AdamW."""

    SGD = "sgd"
    ADAMW = "adamw"


class Schedule(StrEnum):
    """Learning rate over the run: constant, cosine decay, one-cycle, or divided by 10 at each
    plateau of the validation loss (twice; the plateau after that is convergence); each after
    warm-up."""

    CONSTANT = "constant"
    COSINE = "cosine"
    ONECYCLE = "onecycle"
    PLATEAU = "plateau"


class Precision(StrEnum):
    """Training arithmetic: fp32, bf16 autocast, or auto (bf16 only where it is fast)."""

    FP32 = "fp32"
    BF16 = "bf16"
    AUTO = "auto"


class Device(StrEnum):
    """Where to train: the CPU, a CUDA GPU, or auto (CUDA when available)."""

    CPU = "cpu"
    CUDA = "cuda"
    AUTO = "auto"


class Loss(StrEnum):
    """Depth loss on the target (train/losses.py): the paper's MSE, or MSE plus relative (or
    log-ratio) and structural terms."""

    MSE = "mse"
    MSE_REL = "mse+rel"
    MSE_REL_SSIM = "mse+rel+ssim"
    MSE_LOG_SSIM = "mse+log+ssim"


class Recipe(StrEnum):
    """Presets of the optimisation fields; explicit values override them."""

    DEFAULT = "default"
    PAPER = "paper"


# The default recipe was chosen by the sweep in docs/training.md; the paper's is its Sec. 5.
RECIPES: dict[Recipe, dict[str, Any]] = {
    Recipe.PAPER: {
        "optimizer": Optimizer.SGD,
        "lr": 0.01,
        "momentum": 0.9,
        "weight_decay": 0.0,
        "schedule": Schedule.CONSTANT,
        "warmup_epochs": 0.0,
        "clip_grad": 0.0,
        "augment": Augment.NONE,
        "loss": Loss.MSE,
    },
    Recipe.DEFAULT: {
        "optimizer": Optimizer.ADAMW,
        "lr": 2e-3,
        "momentum": 0.9,
        "weight_decay": 1e-4,
        "schedule": Schedule.COSINE,
        "warmup_epochs": 1.0,
        "clip_grad": 1.0,
        "augment": Augment.PHOTOMETRIC,
        "loss": Loss.MSE_REL_SSIM,
    },
}

PositiveFinite = Annotated[float, Field(gt=0, le=10)]


def _field(default: Any, help: str, **limits: Any) -> Any:
    """A setting: its default, its help text (for --help and the docs) and its bounds."""
    return Field(default, description=help, **limits)


class TrainSettings(BaseModel):
    """The optimisation recipe: what a study's ``train:`` block and the command line set."""

    model_config = ConfigDict(extra="forbid", frozen=True, use_enum_values=False)

    recipe: Recipe = _field(Recipe.DEFAULT, "Preset of the optimisation settings below.")
    epochs: int = _field(30, "Epochs to train (early stopping may end sooner).", ge=1, le=100_000)
    batch_size: int = _field(8, "Samples per step (per process under torchrun).", ge=1, le=65_536)
    optimizer: Optimizer | None = _field(None, "Optimizer (recipe default).")
    lr: PositiveFinite | None = _field(None, "Peak learning rate (recipe default).")
    momentum: float | None = _field(None, "SGD momentum / AdamW beta1.", ge=0, lt=1)
    weight_decay: float | None = _field(None, "Decoupled weight decay.", ge=0, le=1)
    schedule: Schedule | None = _field(None, "Learning-rate schedule after warm-up.")
    warmup_epochs: float | None = _field(None, "Linear warm-up length in epochs.", ge=0, le=1000)
    clip_grad: float | None = _field(None, "Clip the gradient norm to this (0: off).", ge=0)
    patience: int = _field(
        5, "Stop when validation improved < 1 % over this many epochs (0: never).", ge=0, le=1000
    )
    augment: Augment | None = _field(
        None,
        "none; random flips; expand (the paper's fourfold flips); photometric (h-flip + "
        "brightness, contrast, gamma, noise, blur).",
    )
    loss: Loss | None = _field(
        None, "Depth loss: mse, mse+rel, mse+rel+ssim, mse+log+ssim (recipe default)."
    )
    limit: int | None = _field(None, "Use only the first N training samples.", ge=1)
    workers: int = _field(
        0, "DataLoader worker processes (0: load in the main process).", ge=0, le=64
    )
    precision: Precision = _field(Precision.AUTO, "fp32, bf16 autocast, or auto.")
    compile: bool = _field(False, "torch.compile the model (slow first step).")
    cache: bool = _field(True, "Use the preprocessed array cache of the data folder.")
    tensorboard: bool = _field(False, "Also log to RUN/tensorboard (the tensorboard extra).")

    @field_validator("lr", "momentum", "weight_decay", "warmup_epochs", "clip_grad")
    @classmethod
    def _finite(cls, value: float | None) -> float | None:
        if value is not None and not math.isfinite(value):
            raise ValueError("must be a finite number")
        return value

    def resolved(self) -> ResolvedSettings:
        """The settings with their unset fields filled from the recipe (none left unset)."""
        return ResolvedSettings.model_validate(self._filled())

    def _filled(self) -> dict[str, Any]:
        preset = RECIPES[self.recipe]
        return {**dict(self), **{k: v for k, v in preset.items() if getattr(self, k) is None}}

    def overridden(self, **values: Any) -> TrainSettings:
        """A copy with the given (non-None) values, validated again."""
        given = {k: v for k, v in values.items() if v is not None}
        return type(self).model_validate({**self.model_dump(), **given})


class TrainConfig(TrainSettings):
    """Everything that defines one run; stored in ``config.json`` and in every checkpoint."""

    data: str = Field(description="Data folder (spdnnc data synth, or KITTI) with targets.")
    out: str = Field(description="Run folder.")
    model: list[str] = Field(default_factory=list, description="Spec files or a model.py.")
    task: Task = _field(Task.DEPTH, "depth, or segmentation (the class-id map as target).")
    input: Inputs = _field(Inputs.GRAY, "Network input: gray, or gray + segmentation.")
    target: Target = _field(Target.POST, "Training target: post, raw, exact or lidar depth.")
    seed: int = _field(0, "Seed of weights, data order and augmentation.", ge=0, le=2**31 - 1)
    device: Device = _field(Device.AUTO, "cpu, cuda or auto.")
    threads: int | None = _field(None, "torch intra-op threads.", ge=1, le=1024)
    init: str | None = _field(
        None,
        "Starting weights: an init.pt from 'spdnnc inherit', or a checkpoint of the same "
        "model (fine-tuning with a new recipe).",
    )

    @model_validator(mode="before")
    @classmethod
    def _segmentation_target(cls, data: Any) -> Any:
        """A segmentation run reads the class-id map, not a depth target: unless one is given,
        its target is the exact depth every synth folder has (post and raw need 'spdnnc data
        targets', which such a run never uses)."""
        task = data.get("task") if isinstance(data, dict) else None
        if task in (Task.SEGMENTATION, Task.SEGMENTATION.value) and data.get("target") is None:
            return {**data, "target": Target.EXACT}
        return data

    def resolved(self) -> ResolvedConfig:
        """The run's settings with the recipe's filled in (none left unset)."""
        return ResolvedConfig.model_validate(self._filled())

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON data (enums as their values)."""
        return self.model_dump(mode="json")


class ResolvedSettings(TrainSettings):
    """:class:`TrainSettings` with every recipe field set: what the recipe code reads."""

    optimizer: Optimizer
    lr: PositiveFinite
    momentum: float
    weight_decay: float
    schedule: Schedule
    warmup_epochs: float
    clip_grad: float
    augment: Augment
    loss: Loss


class ResolvedConfig(ResolvedSettings, TrainConfig):
    """:class:`TrainConfig` with every recipe field set: a run's settings as it trains."""


# What a resumed run may change: how it runs, not what it computes.
MAY_CHANGE_ON_RESUME = frozenset(
    {"epochs", "workers", "threads", "device", "patience", "compile", "cache", "tensorboard", "out"}
)


def resume_conflicts(old: TrainConfig, new: TrainConfig) -> list[str]:
    """The settings that differ between a checkpoint's config and the resuming one.

    Everything but :data:`MAY_CHANGE_ON_RESUME` is fixed; ``epochs`` is fixed too under a
    schedule that depends on the run's length (cosine, one-cycle; not constant or plateau).
    ``data`` is compared by the caller (as resolved paths).
    """
    a, b = old.resolved(), new.resolved()
    fixed = set(TrainConfig.model_fields) - MAY_CHANGE_ON_RESUME - {"data"}
    if b.schedule not in (Schedule.CONSTANT, Schedule.PLATEAU):
        fixed.add("epochs")
    return sorted(k for k in fixed if getattr(a, k) != getattr(b, k))
