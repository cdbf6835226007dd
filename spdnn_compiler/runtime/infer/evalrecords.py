"""The records of ``spdnnc eval``, typed: what an evaluation was of (:class:`CheckpointInfo`: a
checkpoint on a data split; :class:`FolderInfo`: prediction files against ground truth) and
the whole ``--json`` document (:class:`CheckpointEval`, :class:`FolderEval`; read back by
:func:`read_eval_json`).

A field that was never given is left out of the document (a fp32 run has no ``psnr_fp32``,
an eager one no ``engine``); one given as None is written as null (``crop`` without a crop).
The document's keys are sorted, as they always were. Light to import (pydantic only).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from ..model.records import read_json, validate_record
from .options import Crop

Metrics = dict[str, float | None]  # by metric name (metrics.METRIC_KEYS)
MAX_EVAL_JSON_BYTES = 256 << 20  # per_image of a few thousand images is a few MB


class EngineSettings(BaseModel):
    """What the engine was told (``Engine.settings()``): its name, precision and threads, and
    the engine's own keys beside (OpenVINO's properties, ONNX Runtime's options)."""

    model_config = ConfigDict(extra="allow", frozen=True)

    engine: str
    precision: str
    threads: int | None = None


class Given(BaseModel):
    """A record whose unset fields are left out when it is written."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)

    def given(self) -> dict[str, Any]:
        """The fields given (at construction or assigned since), as Python values."""
        return self.model_dump(exclude_unset=True)


class CheckpointInfo(Given):
    """A checkpoint's evaluation on a data split: the split, the truth, the engine, and with
    ``--precision bf16`` the PSNR of the same run in fp32 and the change."""

    split: str
    truth: str
    data: str
    median_scaling: bool
    flip_average: bool
    engine: EngineSettings | None = None  # the engine that ran it (none: eager torch)
    checkpoint: str | None = None
    psnr_fp32: float | None = None
    psnr_change_vs_fp32: float | None = None
    photometric_psnr: dict[str, float | None] | None = None  # by variant (eval --photometric)

    @property
    def shown_truth(self) -> str:
        """What the metrics were scored against, for the first line of the report."""
        return self.truth


class FolderInfo(Given):
    """Predicted depth files against ground-truth PNGs (``eval --pred DIR --gt-dir DIR``)."""

    pred_dir: str
    gt_dir: str
    median_scaling: bool
    max_depth: float
    crop: Crop | None
    files: str | None
    resized: int  # predictions of another size than their ground truth
    missing_predictions: list[str]  # ground truths without a prediction

    @property
    def shown_truth(self) -> str:
        """What the metrics were scored against, for the first line of the report."""
        return self.gt_dir


class Scored(Given):
    """The fields every ``--json`` document has: the method's name, the images scored, the
    mean metrics (exactly the METRIC_KEYS) and the metrics per image."""

    name: str
    images: int = Field(ge=0)
    metrics: Metrics
    per_image: dict[str, Metrics]


class CheckpointEval(Scored, CheckpointInfo):
    """The ``--json`` document of a checkpoint's evaluation."""


class FolderEval(Scored, FolderInfo):
    """The ``--json`` document of prediction files scored against ground truth."""


EvalDocument = CheckpointEval | FolderEval


def document(scored: Scored, info: CheckpointInfo | FolderInfo) -> EvalDocument:
    """The ``--json`` document of an evaluation (its fields given as they were given)."""
    kind = CheckpointEval if isinstance(info, CheckpointInfo) else FolderEval
    return kind.model_validate({**scored.model_dump(), **info.given()})


def read_eval_json(path: Path) -> EvalDocument:
    """An ``spdnnc eval --json`` file, read bounded and validated (a located ModelError if not)."""
    data = read_json(path, "eval --json file", MAX_EVAL_JSON_BYTES)
    folders = isinstance(data, dict) and "pred_dir" in data  # which of the two documents
    kind: type[EvalDocument] = FolderEval if folders else CheckpointEval
    return validate_record(kind, data, path, "eval --json file")
