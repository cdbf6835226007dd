"""A segmenter's predicted labels for a data folder: the input of a gray+seg model trained on what
a segmenter sees (the paper's pipeline), for ``spdnnc data labels`` and the study's
``seg: predicted`` alike.

The labels are written into an *overlay* folder: ``semantic/NAME.png`` holds the segmenter's
class ids (the argmax of its logits, brought back to the image's own size by nearest neighbour)
for every sample of the data, and every other entry of the data folder is a symlink to the
data's own, so the data layer reads the overlay as the data with predicted labels in place of
the renderer's. Nothing is written through those links. The labels' record
(:class:`LabelsRecord`: the key of the segmenter and data they were made from, their digest,
their scores) decides reuse: unchanged key and digest, nothing is written again.

``spdnnc data labels DATA -o OVERLAY`` (:func:`label_folder`) keeps that record in the overlay,
``OVERLAY/labels.json`` (a data folder's own ``labels.json`` is then not linked), writes into a
new or empty folder or one it made before (:func:`check_overlay`), never into DATA, and holds
the folder's lock while it writes. The study keeps its record beside its overlay.

The scores are per-class IoU, mIoU and pixel accuracy against the renderer's ``semantic/`` of the
data, per split, at the segmenter's input size (both maps brought there by nearest neighbour).

This is the training wing's: it scores with :func:`.segmentation.iou` (the inference wing
imports nothing from training), and it only reads models, through :mod:`..model.load`.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import shutil
import stat
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, ValidationError

from ...errors import Location, ModelError, OutputError, SpdnnError, clip
from ...fileio import (
    file_sha256,
    parse_json,
    read_bounded,
    refuse_aliases,
    resolved,
    write_atomic,
)
from ..data.choices import SPLITS, Split
from ..data.classes import NUM_CLASSES
from ..data.fingerprint import data_fingerprint
from ..data.inputs import model_input, read_gray_unit
from ..data.io import read_labels, write_png
from ..data.layout import SEMANTIC
from ..data.sources import DataSource, open_source
from ..lock import LOCK_NAME, folder_lock
from ..model.config import Task
from ..model.load import Loaded, load_for_inference
from ..model.records import Scores
from ..model.safefile import is_checkpoint
from ..model.shipped import checkpoint_path, unknown_name
from ..progress import Progress
from .segmentation import iou

Echo = Callable[[str], None]
BATCH = 16
MAX_RECORD_BYTES = 1 << 20  # the labels' record (a key, a digest, the scores)
MAX_LABEL_BYTES = 64 << 20  # one label PNG read back for the digest
MAX_ENTRIES = 1000  # entries of an existing -o folder looked at (a data folder has ~15)
SKIPPED = frozenset({SEMANTIC, ".cache"})  # never linked into an overlay
RECORD = "labels.json"  # spdnnc data labels' record, in its overlay
TMP = ".tmp-semantic"
OWN_FOLDERS = frozenset({SEMANTIC, TMP, ".cache"})  # an overlay's real folders (.cache: training)
CLI_SKIPPED = SKIPPED | {RECORD, LOCK_NAME}
SEGMENTER_HINT = (
    "give a segmentation checkpoint (spdnnc train SPEC --task segmentation: RUN/best.pt) or a "
    "shipped segmenter's name (spdnnc weights lists them)"
)


class LabelsRecord(BaseModel):
    """The labels' record: the segmenter's and data's identity the labels were made from (the
    key), the labels' digest (:func:`labels_digest`) and their scores per split."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    key: str
    digest: str
    scores: dict[Split, Scores | None]


def labels_key(model: Path, fingerprint: str) -> str:
    """The labels' key: the segmenter file's sha256 and the data's fingerprint."""
    return f"{file_sha256(model)} {fingerprint}"


def labels_digest(folder: Path) -> str:
    """sha256 over the names and bytes of the label PNGs of ``folder``."""
    digest = hashlib.sha256()
    for path in sorted(folder.glob("*.png")):
        body = read_bounded(path, MAX_LABEL_BYTES, "label map")
        digest.update(path.name.encode() + b"\0" + body)
    return digest.hexdigest()


def read_record(record: Path) -> LabelsRecord | None:
    """The labels' record (None when missing or unreadable: the labels are made again)."""
    try:
        raw = read_bounded(record, MAX_RECORD_BYTES, "labels record")
        return LabelsRecord.model_validate(parse_json(raw, "labels record", str(record)))
    except (SpdnnError, ValidationError):
        return None


def record_text(record: LabelsRecord) -> str:
    """The record's file: one JSON line, keys sorted."""
    return json.dumps(record.model_dump(mode="json"), sort_keys=True) + "\n"


def predictions(
    model: torch.nn.Module, data: str | Path | DataSource, names: list[str], size: tuple[int, int]
) -> Iterator[tuple[str, np.ndarray, tuple[int, int]]]:
    """(name, predicted class ids (h,w) uint8 at the model's size, the image's own (H, W))."""
    source = open_source(data)
    for start in range(0, len(names), BATCH):
        chunk = names[start : start + BATCH]
        grays = [read_gray_unit(source.samples[n].left, photo_only=True) for n in chunk]
        x = torch.from_numpy(np.stack([model_input(g, None, size) for g in grays]))
        with torch.inference_mode():
            ids = model(x).argmax(1).to(torch.uint8).numpy()
        for name, gray, pred in zip(chunk, grays, ids, strict=True):
            yield name, pred, (int(gray.shape[0]), int(gray.shape[1]))


def truth(source: DataSource, name: str, size: tuple[int, int]) -> np.ndarray | None:
    """The renderer's class ids of ``name`` at ``size`` (nearest), or None without any."""
    if source.seg_folder is None or not source.segmentation_path(name).is_file():
        return None
    labels = read_labels(source.segmentation_path(name))
    return cv2.resize(labels, (size[1], size[0]), interpolation=cv2.INTER_NEAREST)


def add_pixels(matrix: np.ndarray, pred: np.ndarray, truth: np.ndarray | None) -> None:
    """Count ``pred`` against ``truth`` into the confusion ``matrix`` (row = true class)."""
    if truth is not None:
        t = np.clip(truth.astype(np.int64), 0, NUM_CLASSES - 1).ravel()
        cells = np.bincount(
            t * NUM_CLASSES + pred.astype(np.int64).ravel(), minlength=NUM_CLASSES**2
        )
        matrix += cells.reshape(NUM_CLASSES, NUM_CLASSES)


def matrix_scores(matrix: np.ndarray) -> dict[str, float | None] | None:
    """Per-class IoU, mIoU and pixel accuracy of a confusion matrix; None when it is empty."""
    return iou(torch.from_numpy(matrix)) if matrix.sum() else None


def link_overlay(source_root: Path, overlay: Path, skipped: frozenset[str] = SKIPPED) -> None:
    """``overlay`` as links to every entry of ``source_root`` but those ``skipped`` (and
    temporaries); a link whose entry ``source_root`` lacks (left by other data) is removed."""
    overlay.mkdir(parents=True, exist_ok=True)
    entries = sorted(source_root.iterdir())
    wanted = {e.name for e in entries}
    for stale in sorted(overlay.iterdir()):
        if stale.is_symlink() and (stale.name not in wanted or stale.name in skipped):
            stale.unlink()
    for entry in entries:
        if entry.name in skipped or entry.name.startswith(".tmp"):
            continue
        link = overlay / entry.name
        if link.is_symlink() and os.readlink(link) == str(entry.resolve()):
            continue
        if link.is_symlink() or link.is_file():
            link.unlink()
        elif link.exists():
            shutil.rmtree(link)
        link.symlink_to(entry.resolve(), target_is_directory=entry.is_dir())


def overlay_source(folder: Path) -> Path | None:
    """The data folder a labels overlay (this command's ``--out``) was made from, read from its
    links; None when ``folder`` is no overlay."""
    if not (folder / RECORD).is_file():
        return None
    for entry in sorted(folder.iterdir()):
        if entry.is_symlink() and entry.name not in OWN_FOLDERS:
            return Path(os.readlink(entry)).parent
    return None


def _unchanged(old: LabelsRecord | None, key: str, semantic: Path) -> bool:
    try:
        return old is not None and old.key == key and old.digest == labels_digest(semantic)
    except SpdnnError:  # a label file that cannot be read: made again
        return False


def _predict_into(
    folder: Path,
    model: torch.nn.Module,
    source: DataSource,
    size: tuple[int, int],
    desc: str | None,
) -> dict[Split, Scores | None]:
    """Every sample's labels as ``folder/NAME.png`` at its image's size; their scores per split."""
    scores: dict[Split, Scores | None] = {}
    bar = Progress(len(source.samples), desc or "", enabled=desc is not None, unit="image")
    try:
        for split in SPLITS:
            matrix = np.zeros((NUM_CLASSES, NUM_CLASSES), np.int64)
            for name, pred, (h, w) in predictions(model, source, source.names(split), size):
                full = cv2.resize(pred, (w, h), interpolation=cv2.INTER_NEAREST)
                write_png(folder / f"{name}.png", full)
                add_pixels(matrix, pred, truth(source, name, size))
                bar.update(1)
            scores[split] = matrix_scores(matrix)
    finally:
        bar.close()
    return scores


def write_labels(
    data: str | Path | DataSource,
    overlay: Path,
    record: Path,
    model: torch.nn.Module,
    size: tuple[int, int],
    key: str,
    echo: Echo,
    skipped: frozenset[str] = SKIPPED,
    desc: str | None = None,
) -> tuple[LabelsRecord, bool]:
    """The overlay of ``data`` with ``model``'s labels for every image (reused when ``key``, the
    segmenter's and data's identity, and the labels' digest are unchanged), its record written
    at ``record`` (never through the overlay's links); returns it and whether it was written.
    ``data``: a folder, or its source already opened. ``desc``: its progress on stderr
    (:class:`..progress.Progress`); None: none."""
    source = open_source(data)
    semantic = overlay / SEMANTIC
    old = read_record(record)
    if old is not None and _unchanged(old, key, semantic):
        return old, False
    echo(f"{overlay}: writing the segmenter's labels for {len(source.samples)} images")
    link_overlay(source.root, overlay, skipped)
    tmp = overlay / TMP
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    scores = _predict_into(tmp, model, source, size, desc)
    shutil.rmtree(semantic, ignore_errors=True)
    tmp.rename(semantic)
    new = LabelsRecord(key=key, digest=labels_digest(semantic), scores=scores)
    write_atomic(record, record_text(new))
    return new, True


# -- spdnnc data labels -----------------------------------------------------------------------


def load_segmenter(arg: str) -> tuple[Loaded, Path]:
    """A trained gray-input segmenter named by ``arg`` (a shipped model's name or a checkpoint)
    and its file; a ModelError for anything else (a depth model, a spec without weights)."""
    unknown = unknown_name(arg)
    if unknown is not None:  # a mistyped shipped name: did you mean ...
        raise unknown
    path = Path(checkpoint_path(arg))
    where = Location(str(arg))
    if not is_checkpoint(path):  # nothing there, a folder, a spec, a model.py (never run)
        what = "no such file" if _kind(path) is None or not arg else "not a checkpoint file"
        raise ModelError(
            f"this is not a checkpoint ({what}): the labels are predicted by a trained segmenter",
            where,
            hint=SEGMENTER_HINT,
        )
    loaded = load_for_inference([str(path)])
    if loaded.checkpoint is None:
        raise ModelError("this is not a checkpoint", where, hint=SEGMENTER_HINT)
    if loaded.checkpoint.config.task is not Task.SEGMENTATION:
        raise ModelError(
            "this checkpoint is a depth model: the labels are predicted by a segmenter "
            "(--task segmentation)",
            where,
            hint=SEGMENTER_HINT,
        )
    if loaded.channels != 1:
        raise ModelError(
            f"this segmenter takes {loaded.channels} input channels; the labels are predicted "
            "from the gray image alone",
            where,
            hint=SEGMENTER_HINT,
        )
    return loaded, path


def _kind(path: Path) -> int | None:
    """``path``'s own mode (a link not followed), None when there is nothing."""
    try:
        return os.lstat(path).st_mode
    except FileNotFoundError:
        return None


def check_overlay(overlay: Path, data: Path) -> None:
    """OutputError (nothing touched) unless ``overlay`` may take the labels of ``data``: a new
    or empty folder, or one this command made (its record, links, and its own folders), that is
    not ``data``, does not lie inside it and does not hold it."""
    refuse_aliases(overlay, [data], "labels folder")
    if resolved(data).is_relative_to(resolved(overlay)):
        raise OutputError(
            f"the data folder ({clip(str(data), 200)}) lies inside the labels folder",
            Location(str(overlay)),
            hint="write the labels somewhere else",
        )
    if _kind(overlay) is None:
        return
    if not overlay.is_dir():
        raise OutputError(
            "cannot write the labels folder here: it is not a folder",
            Location(str(overlay)),
            hint="name a new folder for -o",
        )
    with os.scandir(overlay) as found:
        names = [e.name for e in itertools.islice(found, MAX_ENTRIES + 1)]
    names = [n for n in names if n != LOCK_NAME]
    if not names:
        return
    hint = "name a new (or empty) folder for -o; a labels folder is rewritten only by this command"
    mode = _kind(overlay / RECORD)
    ours = mode is not None and stat.S_ISREG(mode) and len(names) <= MAX_ENTRIES
    if not ours or read_record(overlay / RECORD) is None:
        raise OutputError(
            f"this folder is not a labels folder of 'spdnnc data labels' (no {RECORD} of one)",
            Location(str(overlay)),
            hint=hint,
        )
    for name in sorted(names):
        mode = _kind(overlay / name)
        ours = name == RECORD or (name in OWN_FOLDERS and mode is not None and stat.S_ISDIR(mode))
        link = mode is not None and stat.S_ISLNK(mode) and name not in OWN_FOLDERS
        if not ours and not link:  # its own folders are real folders, never links
            raise OutputError(
                "this labels folder holds a file this command did not make (a labels folder "
                f"holds links into the data, the folder {SEMANTIC}/ and {RECORD})",
                Location(str(overlay / name)),
                hint=hint,
            )


@dataclass(frozen=True)
class Labelled:
    """What ``spdnnc data labels`` did: the record, whether it wrote the labels, the data's
    samples per split, whether the data has labels of its own to score against and the
    segmenter's input size (H, W), where they were scored."""

    record: LabelsRecord
    written: bool
    counts: dict[Split, int]
    scored: bool
    size: tuple[int, int]


def label_folder(data: Path, model: str, overlay: Path, echo: Echo) -> Labelled:
    """``spdnnc data labels DATA --model MODEL -o OVERLAY``: ``model``'s labels for every sample
    of ``data`` in ``overlay`` (checked first), reused when the model and data are unchanged."""
    source = open_source(data)
    check_overlay(overlay, data)
    loaded, path = load_segmenter(model)
    # the data's resolved folder too: the overlay's links point there (moved data: relinked)
    key = f"{labels_key(path, data_fingerprint(source))} {resolved(source.root)}"
    record = overlay / RECORD
    with folder_lock(overlay, "labels folder"):
        if read_record(record) is None:  # marks the folder as this command's from the start
            write_atomic(record, record_text(LabelsRecord(key=key, digest="", scores={})))
        done, written = write_labels(
            source, overlay, record, loaded.model, loaded.size, key, echo, CLI_SKIPPED, "labels"
        )
    counts: dict[Split, int] = {s: len(source.names(s)) for s in SPLITS}
    own = source.seg_folder is not None and (source.root / source.seg_folder).is_dir()
    return Labelled(done, written, counts, own, loaded.size)


def score_lines(done: Labelled) -> list[str]:
    """The labels' scores against the data's own labels, one line per split."""
    if not done.scored:
        return ["the data has no semantic/ of its own: the labels are not scored"]
    h, w = done.size
    lines = [f"against the data's own semantic/ (at the segmenter's {h}x{w}):"]
    for split in SPLITS:
        count = done.counts[split]
        head = f"  {split:5s} ({count} image{'' if count == 1 else 's'}):"
        scores = done.record.scores.get(split) or {}
        miou, accuracy = scores.get("miou"), scores.get("pixel_accuracy")
        if miou is None or accuracy is None:
            lines.append(f"{head} no labels to score")
        else:
            lines.append(f"{head} mIoU {miou:.3f}, pixel accuracy {accuracy:.3f}")
    return lines
