"""The record of a shipped model (``weights/NAME.json``), declared once: :class:`ShippedRecord`
for a depth model, :class:`SegmenterRecord` for a segmenter (``"task": "segmentation"``).

``tools/ship.py`` writes it, ``tools/model_card.py`` renders the card from it,
``tools/readme_figures.py`` takes the README's figures from it and ``spdnnc weights`` lists its
headline. :meth:`ShippedRecord.text` is the file's text (one-space indent, sorted keys), so a
record read and written again is the same bytes; a key the writer left out (an older record's
``test_flip_average``) stays out. :func:`read_record` reads either kind.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal, Self

from pydantic import BaseModel, ConfigDict, Field

from ..data.choices import Labels
from ..data.inputs import Inputs
from .config import Precision, ResolvedConfig, Target
from .records import EpochRow, read_json, read_json_record, validate_record

MAX_RECORD_BYTES = 1024 * 1024
Count = Annotated[int, Field(ge=0, le=10**12)]
# One method's mean metrics, by metric name (psnr, ssim, a1, ...; None where undefined): the
# metric tables of evaluate_model and the baselines, whose keys the card and README iterate.
Metrics = dict[str, float | None]


class Record(BaseModel):
    """A part of the record: every key declared, none unknown, no NaN or infinity."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ShippedData(Record):
    """The data folder the model was trained and tested on."""

    folder: str
    train: Count
    val: Count
    test: Count
    depth_brightness_pearson: float
    depth_brightness_partial_given_row: float
    # A gray+seg model's second channel: the renderer's class ids (exact), or a segmenter's
    # (predicted: the folder is a `spdnnc data labels` overlay); an older record has no key.
    labels: Labels | None = None


class PhotoShortcut(Record):
    """The brightness shortcut on one photo: the predicted depth's correlation with brightness,
    and its partial correlation given the image row."""

    pearson: float
    partial_given_row: float
    outdoor: bool


class CheckSet(Record):
    """The check set (``count`` scenes rendered with ``seed``) and the model's metrics on it, by
    split: what tests/training/test_shipped.py reproduces."""

    count: Count
    seed: Count
    metrics: dict[str, Metrics]


class WarmStart(Record):
    """What a fine-tuned model started from: the checkpoint, its epochs and its loss."""

    model_config = ConfigDict(populate_by_name=True)

    start: str = Field(alias="from")
    epochs: Count
    loss: str


class Previous(Record):
    """The headline figures of the model this one replaced."""

    commit: str
    epochs: Count
    loss: str
    test: Metrics
    photometric: dict[str, float]
    photos: dict[str, PhotoShortcut]
    # The data folder ``test`` and ``photometric`` were measured on, when the new model's
    # differs from the old one's: the old model evaluated again on the new test split.
    data: str | None = None


class ModelRecord(Record):
    """What every shipped model's record has: its name and its test metrics, the model's
    (``"model"``) beside each baseline's (by label); read and written the same way."""

    name: str
    if TYPE_CHECKING:  # declared by each kind, where its errors name it in order
        test: dict[str, Metrics]

    @property
    def model_test(self) -> Metrics:
        """The model's own test metrics."""
        return self.test.get("model", {})

    @property
    def baselines(self) -> dict[str, Metrics]:
        """Every baseline's test metrics, by label."""
        return {k: v for k, v in self.test.items() if k != "model"}

    def text(self) -> str:
        """The file's text: one-space indent, sorted keys, the keys given (and only those)."""
        body = self.model_dump(mode="json", by_alias=True, exclude_unset=True)
        return json.dumps(body, indent=1, sort_keys=True) + "\n"

    @classmethod
    def read(cls, path: Path) -> Self:
        """``weights/NAME.json``, read bounded and validated (a located ModelError if not)."""
        return read_json_record(cls, path, "model record", MAX_RECORD_BYTES)


class ShippedRecord(ModelRecord):
    """``weights/NAME.json`` of a depth model: how it was made (recipe, data, epochs, commands),
    its test metrics against every baseline (exact and LIDAR-like truth), its photometric
    invariance (test PSNR by input change), the brightness shortcut on photos, and its check
    set."""

    input: Inputs
    target: Target
    epochs: Count
    best_epoch: Count
    converged: bool
    train_seconds: Annotated[float, Field(ge=0)]
    parameters: Count
    recipe: ResolvedConfig
    precision: Precision
    data: ShippedData
    test: dict[str, Metrics]  # "model" and each baseline's label
    test_lidar: dict[str, Metrics]
    test_flip_average: Metrics | None = None  # eval --flip-average (not in older records)
    photometric: dict[str, float]
    photos: dict[str, PhotoShortcut]  # empty for a gray+seg model
    check: CheckSet
    history: list[EpochRow]
    commands: list[str]
    init: WarmStart | None
    data_commit: str | None = None
    commit: str
    previous: Previous | None = None

    def replaced(self) -> Previous:
        """This model's headline figures, for the record of the model that replaces it."""
        return Previous(
            commit=self.commit,
            epochs=self.epochs,
            loss=self.recipe.loss.value,
            test=self.model_test,
            photometric=self.photometric,
            photos=self.photos,
        )


class SegmenterData(Record):
    """The data folder a segmenter was trained and tested on: its split sizes."""

    folder: str
    train: Count
    val: Count
    test: Count


class PreviousSegmenter(Record):
    """The headline figures of the segmenter this one replaced."""

    commit: str
    epochs: Count
    test: Metrics


class SegmenterRecord(ModelRecord):
    """``weights/NAME.json`` of a segmenter (``spdnnc train --task segmentation``): how it was
    made (recipe, data, epochs, commands), its scores on the data's test split (``iou_CLASS``
    per class, ``miou``, ``pixel_accuracy``: :func:`..train.segmentation.iou`) beside the
    baselines', and its check set (the same scores by split)."""

    task: Literal["segmentation"]
    input: Inputs
    classes: list[str]  # the class of each output channel, by id
    epochs: Count
    best_epoch: Count
    converged: bool
    train_seconds: Annotated[float, Field(ge=0)]
    parameters: Count
    recipe: ResolvedConfig
    precision: Precision
    data: SegmenterData
    test: dict[str, Metrics]  # "model" and each baseline's label
    check: CheckSet
    history: list[EpochRow]
    commands: list[str]
    data_commit: str | None = None
    commit: str
    previous: PreviousSegmenter | None = None

    def replaced(self) -> PreviousSegmenter:
        """This segmenter's headline figures, for the record of the one that replaces it."""
        return PreviousSegmenter(commit=self.commit, epochs=self.epochs, test=self.model_test)


AnyRecord = ShippedRecord | SegmenterRecord


def record_kind(data: object) -> type[ShippedRecord] | type[SegmenterRecord]:
    """The record class a parsed ``weights/NAME.json`` is read as: by its ``task`` key."""
    segmenter = isinstance(data, dict) and data.get("task") == "segmentation"
    return SegmenterRecord if segmenter else ShippedRecord


def read_record(path: Path) -> AnyRecord:
    """``weights/NAME.json`` of either kind, read bounded and validated (a located ModelError
    if not)."""
    data = read_json(path, "model record", MAX_RECORD_BYTES)
    return validate_record(record_kind(data), data, path, "model record")
