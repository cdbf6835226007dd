"""tools/ship.py's part for a segmentation run (``spdnnc train --task segmentation``).

The record (:class:`SegmenterRecord`) holds how the segmenter was made (data, epochs, the
commands) and its scores on the data folder's test split, each a confusion matrix scored by
:func:`spdnn_compiler.runtime.train.segmentation.iou` (per-class IoU, mIoU, pixel accuracy) as
training's validation and the study score a segmenter: the model's through the study's
:func:`own_test_scores`, beside two baselines of the training split's labels, the majority class
everywhere and the per-pixel class prior (each pixel its most frequent class). The truth is the
renderer's class-id map at the model's input size (nearest neighbour). The check set's scores,
split by split, let tests/training/test_shipped.py compare; the example is the first test
image, its predicted class map and its true one (CamVid's colours).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from spdnn_compiler.runtime.data.classes import CLASSES, NUM_CLASSES
from spdnn_compiler.runtime.data.dataset import DepthDataset
from spdnn_compiler.runtime.data.io import encode_png
from spdnn_compiler.runtime.data.layout import read_manifest
from spdnn_compiler.runtime.data.limits import SYNTH_VERSIONS
from spdnn_compiler.runtime.model import checkpoint
from spdnn_compiler.runtime.model.checkpoint import Checkpoint
from spdnn_compiler.runtime.model.load import Loaded
from spdnn_compiler.runtime.model.records import EpochRow, RunRecord
from spdnn_compiler.runtime.model.shiprecord import (
    CheckSet,
    Metrics,
    PreviousSegmenter,
    SegmenterData,
    SegmenterRecord,
)
from spdnn_compiler.runtime.study.segmenter import own_test_scores
from spdnn_compiler.runtime.train.segmentation import confusion, iou, split_input

BATCH = 16
HISTORY = {"epoch", "train_loss", "val_loss", "val_miou", "val_accuracy"}  # columns kept
MAJORITY, PIXEL_PRIOR = "Majority class", "Per-pixel class prior"
SPLITS = ("train", "val", "test")
SYNTH_SIZE = [160, 528]  # spdnnc data synth's default --size
# CamVid's colours of its 11 classes (RGB), by class id: the example's class maps.
PALETTE = np.array(
    [
        (128, 128, 128),  # sky
        (128, 0, 0),  # building
        (192, 192, 128),  # pole
        (128, 64, 128),  # road
        (60, 40, 222),  # pavement
        (128, 128, 0),  # tree
        (192, 128, 128),  # sign
        (64, 64, 128),  # fence
        (64, 0, 128),  # car
        (64, 64, 0),  # pedestrian
        (0, 128, 192),  # bicyclist
    ],
    dtype=np.uint8,
)
Predict = Callable[[torch.Tensor], torch.Tensor]  # gray (B,1,H,W) -> logits (B,K,H,W)


@dataclass(frozen=True)
class Made:
    """What tools/ship.py knows of any run: the commit now, the data's, the run's train
    command and the check set's scores."""

    commit: str
    data_commit: str
    train: str
    check: CheckSet


def label_batches(
    data: str, split: str, size: tuple[int, int]
) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
    """(gray (B,1,H,W), class ids (B,H,W)) of one split at ``size``, as training reads them."""
    dataset = DepthDataset(data, split, "gray+seg", "exact", size)
    for start in range(0, len(dataset), BATCH):
        yield split_input(dataset.batch(range(start, min(start + BATCH, len(dataset))))["input"])


def class_scores(predict: Predict, data: str, split: str, size: tuple[int, int]) -> Metrics:
    """Per-class IoU, mIoU and pixel accuracy of ``predict`` on one split."""
    matrix = torch.zeros(NUM_CLASSES, NUM_CLASSES, dtype=torch.int64)
    for gray, labels in label_batches(data, split, size):
        matrix += confusion(predict(gray), labels)
    return iou(matrix)


def model_predict(loaded: Loaded) -> Predict:
    """The segmenter's logits."""

    def predict(gray: torch.Tensor) -> torch.Tensor:
        with torch.inference_mode():
            return loaded.model(gray).float()

    return predict


def fixed_predict(ids: torch.Tensor) -> Predict:
    """Every image predicted as the class map ``ids`` (H, W)."""
    logits = F.one_hot(ids.long(), NUM_CLASSES).permute(2, 0, 1).float()
    return lambda gray: logits.expand(len(gray), *logits.shape)


def class_counts(data: str, size: tuple[int, int]) -> torch.Tensor:
    """(K, H, W): how often each class is the truth at each pixel over the training split."""
    counts = torch.zeros(NUM_CLASSES, *size, dtype=torch.int64)
    for _, labels in label_batches(data, "train", size):
        counts += F.one_hot(labels, NUM_CLASSES).sum(0).permute(2, 0, 1)
    return counts


def split_scores(loaded: Loaded, data: str) -> dict[str, Metrics]:
    """The model's test scores (the study's :func:`own_test_scores`) and the baselines'."""
    size = loaded.size
    counts = class_counts(data, size)
    majority = torch.full(size, int(counts.sum((1, 2)).argmax()))
    return {
        "model": own_test_scores(loaded.model, data, size) or {},
        MAJORITY: class_scores(fixed_predict(majority), data, "test", size),
        PIXEL_PRIOR: class_scores(fixed_predict(counts.argmax(0)), data, "test", size),
    }


def check_scores(loaded: Loaded, folder: Path) -> dict[str, Metrics]:
    """The segmenter's scores on every split of the check set."""
    return {s: class_scores(model_predict(loaded), str(folder), s, loaded.size) for s in SPLITS}


def example(loaded: Loaded, data: str, out: Path) -> None:
    """input | predicted classes | true classes of the first test image, as a PNG."""
    dataset = DepthDataset(data, "test", "gray+seg", "exact", loaded.size)
    gray, labels = split_input(dataset.batch([0])["input"])
    pred = model_predict(loaded)(gray).argmax(1)[0].numpy()
    image = (gray[0, 0].numpy() * 255).astype(np.uint8)
    panels = [np.stack([image] * 3, -1), PALETTE[pred], PALETTE[labels[0].numpy()]]
    out.write_bytes(encode_png(np.concatenate(panels, axis=0)))


def synth_command(data: str) -> str:
    """The ``spdnnc data synth`` line that renders ``data`` again (from its manifest)."""
    manifest = read_manifest(Path(data))
    flags = [f"--out {data}"]
    count = manifest.count if manifest.count is not None else sum(map(len, manifest.split.values()))
    flags.append(f"--count {count}")
    if manifest.seed is not None:
        flags.append(f"--seed {manifest.seed}")
    if manifest.version is not None and manifest.version != SYNTH_VERSIONS[-1]:
        flags.append(f"--synth-version {manifest.version}")
    if manifest.size != SYNTH_SIZE:
        flags.append(f"--size {manifest.size[0]}x{manifest.size[1]}")
    return f"spdnnc data synth {' '.join(flags)}"


def data_summary(data: str, size: tuple[int, int]) -> SegmenterData:
    """The data folder's split sizes (the samples with a class-id map)."""
    sizes = {s: len(DepthDataset(data, s, "gray+seg", "exact", size)) for s in SPLITS}
    return SegmenterData(folder=data, **sizes)


def run_fields(ckpt: Checkpoint, last: Checkpoint, config: RunRecord) -> dict[str, Any]:
    """What every shipped record (depth or segmenter) takes from its run: epochs (``last``, the
    whole run), the best epoch and size (``ckpt``, best.pt), time, recipe and precision."""
    return {
        "epochs": last.epoch,
        "best_epoch": ckpt.best_epoch,
        "converged": last.converged,
        "train_seconds": sum(r.seconds for r in last.history),
        "parameters": ckpt.parameters,
        "recipe": config.settings.resolved(),
        "precision": config.precision_used,
    }


def record(
    name: str,
    run: Path,
    data: str,
    loaded: Loaded,
    ckpt: Checkpoint,
    made: Made,
    previous: PreviousSegmenter | None,
) -> SegmenterRecord:
    """Everything the segmenter's card says, as the typed record."""
    config = RunRecord.read(run)
    last = checkpoint.load(run / "last.pt")  # the whole run (best.pt stops at the best epoch)
    rows = last.history
    return SegmenterRecord(
        name=name,
        task="segmentation",
        input=ckpt.config.input,
        classes=[CLASSES[i] for i in range(NUM_CLASSES)],
        **run_fields(ckpt, last, config),
        data=data_summary(data, loaded.size),
        test=split_scores(loaded, data),
        check=made.check,
        history=[EpochRow.model_validate(r.model_dump(include=HISTORY)) for r in rows],
        commands=[synth_command(data), made.train],
        data_commit=made.data_commit,
        commit=made.commit,
        previous=previous,
    )
