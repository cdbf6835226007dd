"""The segmentation model's table (``seg: predicted``): per-class IoU, mIoU and pixel accuracy on
its own test split and, against the renderer's labels, on each split of the depth data."""

from __future__ import annotations

from ..data.classes import CLASSES
from ..model.records import Scores
from .results import SegmenterInfo, StudyResults
from .tablemodel import Cell, Group, Row, Table


def _text(scores: Scores | None, key: str) -> str:
    value = None if scores is None else scores.get(key)
    return "-" if value is None else f"{value:.3f}"


def segmenter_lines(info: SegmenterInfo) -> list[str]:
    """Where the segmenter was trained and what it cost."""
    t = info.training
    state = "converged" if t.converged else "not converged"
    return [
        f"{info.label}: {info.parameters:,} parameters, {info.flops / 1e9:.3f} GFLOPs per image; "
        f"trained (cross-entropy) on '{info.data}' ({info.train} train, {info.val} val, "
        f"{info.test} test scenes), rendered apart from the depth data and sharing no image "
        f"with it; {len(t.history)} of {t.epochs} epochs, best epoch {t.best_epoch} ({state}), "
        f"{t.train_seconds:,.1f} s.",
        "Its predicted labels (argmax, at its input size, then nearest-neighbour to each "
        "image's size) replace the renderer's for every image the seg: predicted runs read: "
        "they train, validate and test on predicted labels. IoU per class over the classes "
        "present; '-': a class absent from both truth and prediction.",
    ]


def segmenter_table(results: StudyResults) -> Table | None:
    """The segmenter's scores, or None when the study fed exact labels only."""
    info = results.segmenter
    if info is None:
        return None
    columns = [("Own test split", info.own_test)]
    columns += [
        (f"Depth data {split}", info.depth_data.get(split)) for split in ("train", "val", "test")
    ]
    keys = [("miou", "mIoU"), ("pixel_accuracy", "Pixel accuracy")]
    keys += [(f"iou_{name}", f"IoU {name}") for name in CLASSES.values()]
    rows = [Row(label, [Cell(_text(scores, key)) for _, scores in columns]) for key, label in keys]
    return Table(
        "segmenter",
        "The segmentation model behind seg: predicted, against the renderer's labels",
        ["Score", *(name for name, _ in columns)],
        [Group("", rows[:2]), Group("Per class", rows[2:])],
        segmenter_lines(info),
    )
