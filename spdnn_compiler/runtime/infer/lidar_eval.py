"""``spdnnc eval --pred PRED --gt-dir GT``: depth maps scored against (sparse) ground truth.

The ground truth is the KITTI 16-bit encoding (metres x 256, 0 = no measurement), for example
the LIDAR maps of ``spdnnc data lidar``; only its measured pixels count. Both folders are read
recursively (links followed, each real folder once) and a file's *key* is its path below its
folder without the suffix. A prediction is ``KEY.png`` or ``KEY_depth.png`` (16-bit, what
``spdnnc predict`` writes) or ``KEY_depth.npy`` / ``KEY.npy`` (float metres, preferred when both
exist); ``*_color.png`` is skipped. A prediction answers the ground truth of the same key, or,
when only one ground truth fits, one whose key ends with the prediction's at a folder boundary
(or the other way round): ``preds/0000000069_depth.png`` answers
``gt/2011_09_26/2011_09_26_drive_0002_sync/image_02/data/0000000069.png``.

As monodepth2's evaluation: a prediction of another size is resized to the ground truth's
(bilinear, on depth; monodepth2 resizes its disparity); the KITTI metrics count ground truth in
(1e-3, ``max_depth``] m with the prediction clamped to [1e-3, ``max_depth``]; ``median_scaling``
scales each prediction by median(gt) / median(pred); ``crop`` keeps the Garg or Eigen region.
``files`` names the frames to score, one per line: the Eigen split's ``<date>/<drive>_sync
FRAME l|r`` (key ``<date>/<drive>_sync/image_02/data/FRAME``; ``r``: ``image_03``) or a key.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from ...errors import DataError, Location, clip
from ...fileio import read_bounded
from ..data.camera import MAX_DEPTH
from ..data.io import MAX_IMAGE_BYTES, read_png16
from ..data.walk import walk_files
from ..progress import Progress
from .evalrecords import FolderInfo
from .evaluate import Evaluation
from .metrics import MetricAccumulator, Metrics, batch_metrics
from .options import Crop

# (top, bottom, left, right) as fractions of the height and width (monodepth2's evaluate_depth)
CROPS: dict[str, tuple[float, float, float, float]] = {
    "garg": (0.40810811, 0.99189189, 0.03594771, 0.96405229),
    "eigen": (0.3324324, 0.91351351, 0.0359477, 0.96405229),
}
DEPTH_SUFFIX, COLOUR_SUFFIX = "_depth", "_color"  # what spdnnc predict appends to a name
MAX_LIST_BYTES = 16 << 20
SIDES = {"l": "image_02", "r": "image_03"}


@dataclass(frozen=True)
class SparseEval:
    """How ``eval --pred`` scores: median scaling, the depth cap, a crop, a frame list."""

    median_scaling: bool = False
    max_depth: float = MAX_DEPTH
    crop: Crop | None = None
    files: Path | None = None
    strict: bool = False  # a ground truth without a prediction is an error


def crop_mask(shape: tuple[int, int], crop: Crop) -> np.ndarray:
    """The boolean (H,W) mask of the Garg or Eigen crop (monodepth2's int32 bounds)."""
    height, width = shape
    top, bottom, left, right = CROPS[crop]
    mask = np.zeros(shape, dtype=bool)
    mask[int(top * height) : int(bottom * height), int(left * width) : int(right * width)] = True
    return mask


def read_file_list(path: Path) -> list[str]:
    """The keys of an Eigen-split-style list (see the module's docstring); DataError at the
    ``file:line`` of a malformed line."""
    path = Path(path)
    if not path.is_file():
        raise DataError("file list not found", Location(str(path)))
    text = read_bounded(path, MAX_LIST_BYTES, "the file list").decode(errors="replace")
    keys = []
    for number, line in enumerate(text.splitlines(), start=1):
        tokens = line.split()
        if not tokens or tokens[0].startswith("#"):
            continue
        where = Location(str(path), number, text=line)
        if len(tokens) == 3 and tokens[2] in SIDES and tokens[1].isdigit():
            key = f"{tokens[0].strip('/')}/{SIDES[tokens[2]]}/data/{int(tokens[1]):010d}"
        elif len(tokens) == 1:
            key = str(Path(tokens[0]).with_suffix("")) if "." in Path(tokens[0]).name else tokens[0]
        else:
            raise DataError("expected 'FOLDER FRAME l|r' (the Eigen split) or one name", where)
        if key.startswith("/") or ".." in key.split("/"):
            raise DataError("a listed name must be a relative path inside the folder", where)
        keys.append(key.strip("/"))
    if not keys:
        raise DataError("the file list names no frame", Location(str(path)))
    return keys


def _files(folder: Path, what: str, predictions: bool) -> dict[str, Path]:
    """The depth files of a folder (recursively) by key."""
    if not folder.is_dir():
        raise DataError(f"{what} folder not found", Location(str(folder)))
    found: dict[str, Path] = {}
    rank: dict[str, tuple[bool, bool]] = {}
    for path in walk_files(folder):
        suffix = path.suffix.lower()
        if suffix != ".png" and not (predictions and suffix == ".npy"):
            continue
        key = path.relative_to(folder).with_suffix("").as_posix()
        if predictions and key.endswith(COLOUR_SUFFIX):
            continue
        if predictions:  # float .npy over a PNG; a_depth.png (predict's) over a.png (an
            key = key.removesuffix(DEPTH_SUFFIX)  # input photo predict wrote beside)
            mine = (suffix == ".npy", path.stem != Path(key).name)
            if key in found and rank[key] >= mine:
                continue
            rank[key] = mine
        found[key] = path
    if not found:
        kinds = "PNG or .npy" if predictions else "PNG"
        raise DataError(
            f"no {kinds} files in the {what} folder",
            Location(str(folder)),
            hint="depth maps are 16-bit PNGs of metres x 256 (0 = invalid)",
        )
    return found


def _suffixes(key: str) -> list[str]:
    """``a/b/c``, ``b/c``, ``c``: the key and its endings at folder boundaries."""
    parts = key.split("/")
    return ["/".join(parts[i:]) for i in range(len(parts))]


class KeyIndex:
    """Finds, for a key, the one key of a set that equals it or ends it (or that it ends)."""

    def __init__(self, keys: Iterable[str], what: str) -> None:
        self.keys = set(keys)
        self.what = what
        self.endings: dict[str, list[str]] = {}
        for key in sorted(self.keys):
            for ending in _suffixes(key):
                self.endings.setdefault(ending, []).append(key)

    def find(self, key: str) -> str | None:
        """The matching key, None if none; DataError if several match."""
        if key in self.keys:
            return key
        hits = self.endings.get(key) or [s for s in _suffixes(key)[1:] if s in self.keys][:1]
        if len(hits) > 1:
            raise DataError(
                f"{clip(key, 120)} matches {len(hits)} {self.what} files ({clip(hits[0], 120)}, "
                f"{clip(hits[1], 120)} ...)",
                hint="name the predictions by their path (spdnnc predict DIR -r keeps it)",
            )
        return hits[0] if hits else None


def read_prediction(path: Path) -> np.ndarray:
    """A predicted depth map (H,W) float32 in metres: a 16-bit PNG or a 2-D float ``.npy``."""
    if path.suffix.lower() != ".npy":
        return read_png16(path)
    where = Location(str(path))
    try:
        if path.stat().st_size > MAX_IMAGE_BYTES:
            raise DataError(f"more than {MAX_IMAGE_BYTES:,} bytes", where)
        array = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise DataError(f"cannot read the .npy file ({clip(str(exc), 120)})", where) from None
    if array.ndim != 2 or not np.issubdtype(array.dtype, np.floating):
        raise DataError(
            f"expected a 2-D float array of metres, got {array.dtype} {array.shape}", where
        )
    return array.astype(np.float32)


def _pairs(
    pred_dir: Path, gt_dir: Path, options: SparseEval
) -> tuple[list[tuple[str, Path, Path]], list[str]]:
    """(ground-truth key, prediction, ground truth) to score, and the keys without prediction."""
    preds, gts = _files(pred_dir, "prediction", True), _files(gt_dir, "ground truth", False)
    wanted = sorted(gts)
    if options.files is not None:
        index = KeyIndex(gts, "ground-truth")
        listed = [(key, index.find(key)) for key in read_file_list(options.files)]
        absent = [key for key, found in listed if found is None]
        if absent:
            raise DataError(
                f"{len(absent)} of {len(listed)} listed frames have no ground truth (first: "
                f"{clip(absent[0], 120)})",
                Location(str(options.files)),
                hint=f"make it with 'spdnnc data lidar ROOT -o {clip(str(gt_dir), 80)}'",
            )
        wanted = [found for _, found in listed if found is not None]
    index, pairs, missing = KeyIndex(preds, "prediction"), [], []
    used: dict[str, str] = {}
    for key in wanted:
        found = index.find(key)
        if found is None:
            missing.append(key)
            continue
        if found in used:
            raise DataError(
                f"the prediction {clip(found, 120)} answers two ground truths: "
                f"{clip(used[found], 120)} and {clip(key, 120)}",
                Location(str(preds[found])),
                hint="name the predictions by their path (spdnnc predict DIR -r keeps it)",
            )
        used[found] = key
        pairs.append((key, preds[found], gts[key]))
    return pairs, missing


def score_pair(
    pred: np.ndarray, gt: np.ndarray, name: str, options: SparseEval
) -> tuple[Metrics, bool]:
    """The metrics of one prediction against its ground truth (resized to it first), and
    whether it was resized."""
    resized = pred.shape != gt.shape
    if resized:  # bring the prediction to the ground truth's grid, as monodepth2 does
        pred = cv2.resize(pred, (gt.shape[1], gt.shape[0]), interpolation=cv2.INTER_LINEAR)
    valid = None if options.crop is None else torch.from_numpy(crop_mask(gt.shape, options.crop))
    row = batch_metrics(
        torch.from_numpy(pred)[None, None],
        torch.from_numpy(gt)[None, None],
        None if valid is None else valid[None, None],
        names=[name],
        median_scaling=options.median_scaling,
        max_depth=options.max_depth,
    )[0]
    return row, resized


def evaluate_folders(
    pred_dir: str, gt_dir: str, options: SparseEval | None = None, *, name: str = "prediction"
) -> Evaluation:
    """Predicted depth files against ground-truth PNGs matched by key (module docstring).

    A ground truth without a prediction is listed in ``info.missing_predictions``
    (``spdnnc eval`` warns with the count); with ``options.strict`` it is an error. Progress:
    a bar on a terminal, else a line on stderr every 30 s (:class:`..progress.Progress`).
    """
    options = options or SparseEval()
    pairs, missing = _pairs(Path(pred_dir), Path(gt_dir), options)
    total = len(pairs) + len(missing)
    if not pairs:
        raise DataError(
            "no prediction answers a ground truth",
            Location(pred_dir),
            hint=f"a prediction NAME.png or NAME_depth.png is matched to {gt_dir}/NAME.png",
        )
    if options.strict and missing:
        raise DataError(
            f"{len(missing)} of {total} ground-truth images have no prediction (first: "
            f"{clip(missing[0], 80)}.png)",
            Location(pred_dir),
            hint="predict every image, or drop --strict to score those present",
        )
    acc, rows, resized = MetricAccumulator(), {}, 0
    progress = Progress(len(pairs), "eval", unit="image")  # a bar, or a line every 30 s
    try:
        for key, pred_path, gt_path in pairs:
            row, was = score_pair(
                read_prediction(pred_path), read_png16(gt_path), str(gt_path), options
            )
            acc.add(row)
            rows[f"{key}.png"] = row
            resized += was
            progress.update()
    finally:
        progress.close()
    info = FolderInfo(
        pred_dir=pred_dir,
        gt_dir=gt_dir,
        median_scaling=options.median_scaling,
        max_depth=options.max_depth,
        crop=options.crop,
        files=None if options.files is None else str(options.files),
        resized=resized,
        missing_predictions=[f"{key}.png" for key in missing],
    )
    return Evaluation(name, acc.mean(), acc.images, rows, info)
