"""The records of a run folder, each declared once: :class:`EpochRow` (one epoch of the history
that the checkpoint, ``log.csv``, ``loss.png`` and a study's results keep) and
:class:`RunRecord` (``RUN/config.json``: the run's settings, what it actually used, and its
status)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, TypeVar

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    SerializationInfo,
    ValidationError,
    model_serializer,
)

from ...errors import Location, ModelError
from ...fileio import parse_json, read_bounded, write_atomic
from ...validation import problem
from .config import Precision, TrainConfig

Count = Annotated[int, Field(ge=0, le=10**12)]
MAX_RECORD_BYTES = 10_000_000  # config.json carries the merged spec: a paper model's is ~10 kB
T = TypeVar("T", bound=BaseModel)

# A segmentation score in [0, 1] (IoU, pixel accuracy), and the scores of a split by name
# (iou_CLASS, miou, pixel_accuracy; None where a class is absent): the labels record's and the
# study's.
Score = Annotated[float, Field(ge=0, le=1)]
Scores = dict[Annotated[str, Field(max_length=40)], Score | None]


class EpochRow(BaseModel):
    """One epoch: its losses and validation scores (depth: PSNR and RMSE; segmentation: mIoU
    and accuracy), the learning rate at its end, its time and whether the run had converged.

    Keys a row does not have are left out when it is written (a depth row has no mIoU), so a
    row is stored as it was given; unknown keys are kept."""

    model_config = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False)

    epoch: Annotated[int, Field(ge=1, le=10**12)]
    step: Count | None = None
    train_loss: float | None = None
    val_loss: float | None = None
    val_psnr: float | None = None
    val_rmse: float | None = None
    val_miou: float | None = None
    val_accuracy: float | None = None
    lr: float | None = None  # the learning rate at the epoch's end
    seconds: Annotated[float, Field(ge=0, le=10**9)] = 0.0
    samples_per_s: float = 0.0
    converged: bool | None = None

    @model_serializer(mode="wrap")
    def _given_only(self, handler: Any, info: SerializationInfo) -> dict[str, Any]:
        data: dict[str, Any] = handler(self)
        unset = set(type(self).model_fields) - self.model_fields_set
        return {k: v for k, v in data.items() if k not in unset}

    @property
    def segmentation(self) -> bool:
        """Whether the row is a segmentation run's (mIoU and accuracy, not PSNR and RMSE)."""
        return self.val_miou is not None


class RunStatus(BaseModel):
    """Where a run stands: epochs trained, the best epoch and its loss, convergence."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    epochs_trained: Count
    best_epoch: Count
    best_val_loss: float | None
    converged: bool


class RunRecord(TrainConfig):
    """``RUN/config.json``: the run's :class:`TrainConfig`, its settings resolved from the
    recipe, the precision and device actually used, the model's origin, hash and spec, the
    versions, and the run's :class:`RunStatus`."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    settings: TrainConfig = Field(alias="resolved")  # every recipe field filled in
    precision_used: Precision
    device_used: str
    processes: Count
    model_origin: str
    source_sha256: str
    spec_yaml: str | None
    parameters: Count
    torch: str
    status: RunStatus

    @property
    def config(self) -> TrainConfig:
        """The run's settings as given (recipe fields left unset stay unset)."""
        return TrainConfig.model_validate(self.model_dump(include=set(TrainConfig.model_fields)))

    def write(self, run: Path) -> None:
        """``run/config.json`` (sorted keys, atomically)."""
        body = self.model_dump(mode="json", by_alias=True)
        text = json.dumps(body, indent=2, sort_keys=True) + "\n"
        write_atomic(run / "config.json", text)

    @classmethod
    def read(cls, run: Path) -> RunRecord:
        """``run/config.json``, read bounded and validated (a located ModelError if not)."""
        path = run / "config.json"
        try:
            return cls.model_validate_json(read_bounded(path, MAX_RECORD_BYTES, "config.json"))
        except ValidationError as exc:
            raise invalid(exc, "config.json", path) from None


def read_json(path: Path, what: str, limit: int) -> object:
    """The JSON document ``path`` (``what``, in messages): read bounded (at most ``limit``
    bytes) and parsed with the hostile-number guards of :func:`.parse_json` (a located
    ModelError if not)."""
    return parse_json(read_bounded(path, limit, what, ModelError), what, str(path), ModelError)


def validate_record(model: type[T], data: object, path: Path, what: str) -> T:
    """``data`` (read from ``path``) as ``model``; a located ModelError naming ``what`` and the
    first bad key if not (``what: 'data.train' is invalid: ...``)."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise invalid(exc, what, path) from None


def invalid(exc: ValidationError, what: str, path: Path) -> ModelError:
    """A record's first validation error (:func:`...validation.problem`), located at its file:
    ``what: 'data.train' is invalid: ...``."""
    return ModelError(f"{what}: {problem(exc)}", Location(str(path)))


def read_json_record(model: type[T], path: Path, what: str, limit: int) -> T:
    """The JSON record ``path`` as ``model``: :func:`read_json`, then :func:`validate_record`."""
    return validate_record(model, read_json(path, what, limit), path, what)
