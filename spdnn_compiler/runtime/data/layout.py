"""The on-disk layout of the data folders in one place: folder and sample names, split, manifest.

See docs/data.md ("Directory layout"). A ``spdnnc data synth`` folder uses the KITTI stereo 2015
names plus ``depth/`` and ``semantic/`` and a ``manifest.json``; ``data targets`` adds
``disp_raw/``, ``disp_post/`` (and, on synth folders, ``lidar/``) and ``targets.json``. A KITTI
stereo 2012 folder uses other names (``colored_0`` ...), spelled here too.

This module imports neither the synthesiser nor the ray caster: opening a real KITTI folder
must stay cheap.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, StrictBool, StrictInt, ValidationError

from ...errors import DataError, Location
from ...fileio import parse_json, read_bounded
from ...validation import problem

MANIFEST = "manifest.json"
TARGET_SETTINGS = "targets.json"  # the matcher settings ``data targets`` used
MAX_SETTINGS_BYTES = 1 << 20
MAX_MANIFEST_BYTES = 64 << 20  # a 1,000,000-sample manifest is about 16 MB

TRAINING = "training"  # a KITTI download holds training/ and testing/
# KITTI stereo 2015 (and synth) folders.
LEFT, RIGHT = "image_2", "image_3"
DISP_OCC, DISP_NOC = "disp_occ_0", "disp_noc_0"
CALIB = "calib_cam_to_cam"
# KITTI stereo 2012 folders: colour (cameras 2, 3) or gray (cameras 0, 1) views.
LEFT_2012_COLOUR, RIGHT_2012_COLOUR = "colored_0", "colored_1"
LEFT_2012_GRAY, RIGHT_2012_GRAY = "image_0", "image_1"
DISP_OCC_2012, DISP_NOC_2012 = "disp_occ", "disp_noc"
CALIB_2012 = "calib"
LEFT_IMAGE_FOLDERS = (LEFT, LEFT_2012_COLOUR, LEFT_2012_GRAY)
# Synth only: exact depth and class ids.
DEPTH, SEMANTIC = "depth", "semantic"
SYNTH_FOLDERS = (LEFT, RIGHT, DISP_OCC, DISP_NOC, DEPTH, SEMANTIC)  # one PNG per sample each
# Synth with ``--velodyne`` (the KITTI object layout's names): one scan and calibration per
# sample, named by the sample (``velodyne/000000_10.bin``, ``calib/000000_10.txt``).
VELODYNE, VELO_CALIB = "velodyne", "calib"
# Written by ``data targets``.
DISP_RAW, DISP_POST, LIDAR = "disp_raw", "disp_post", "lidar"

FRAME = "10"  # KITTI stereo names the reference frame of a scene NNNNNN_10
SPLIT_FRACTIONS = (0.7, 0.2)  # train, val; the rest is test
_SYNTH_NAME = re.compile(r"[0-9]{6,}_10")


def sample_name(index: int) -> str:
    """KITTI 2015 file stem of sample ``index``: ``000007_10``."""
    return f"{index:06d}_{FRAME}"


def frame_index(name: str) -> str:
    """The scene index of a sample stem (``000007_10`` -> ``000007``): its calibration's name."""
    return name.split("_")[0]


def calib_name(name: str) -> str:
    """The calibration file name of sample ``name``: ``000007.txt``."""
    return f"{frame_index(name)}.txt"


def split_names(names: list[str], seed: int) -> dict[str, list[str]]:
    """70/20/10 split: ``names`` permuted by PCG64(seed); first 70 % train, next 20 % val."""
    count = len(names)
    order = np.random.Generator(np.random.PCG64(seed)).permutation(count)
    n_train, n_val = (round(f * count) for f in SPLIT_FRACTIONS)
    names = [names[int(i)] for i in order]
    return {
        "train": sorted(names[:n_train]),
        "val": sorted(names[n_train : n_train + n_val]),
        "test": sorted(names[n_train + n_val :]),
    }


def synth_split(count: int, seed: int) -> dict[str, list[str]]:
    """Seeded 70/20/10 train/val/test split of the names of a ``count``-sample synth folder."""
    return split_names([sample_name(i) for i in range(count)], seed)


def read_json(path: Path, what: str, limit: int) -> Any:
    """Parse a small JSON file; DataError naming it if unreadable, malformed or over ``limit``."""
    try:
        size = path.stat().st_size
        if size > limit:
            raise DataError(
                f"the {what} is {size:,} bytes, more than the {limit:,} allowed",
                Location(str(path)),
            )
        raw = read_bounded(path, limit, f"the {what}")
    except OSError as exc:
        raise DataError(f"cannot read the {what} ({exc})", Location(str(path))) from None
    return parse_json(raw, what, str(path))  # bounded depth: no RecursionError


SYNTH_FORMAT = "spdnn-synth-kitti2015"


class ManifestCalib(BaseModel):
    """The nominal rig of a synth folder: focal length and principal point (px), baseline and
    camera height (m). Each sample's own is in its calibration file."""

    model_config = ConfigDict(frozen=True, allow_inf_nan=False)

    focal: float
    baseline: float | None = None
    cx: float | None = None
    cy: float | None = None
    camera_height: float | None = None


class Manifest(BaseModel):
    """``manifest.json`` of a ``spdnnc data synth`` folder: the synthesiser's version, seed,
    count and image size (height, width), the nominal rig and the ranges each sample's is drawn
    in, the classes, the maps' encoding, the split, and whether the samples have scans.

    What an older folder's manifest lacks is None; :meth:`body` is what the file holds (the
    keys given, so ``velodyne`` only when the folder has scans)."""

    model_config = ConfigDict(frozen=True, allow_inf_nan=False)

    format: str = SYNTH_FORMAT
    version: StrictInt | None = None
    seed: StrictInt | None = None
    count: StrictInt | None = None
    size: Annotated[list[StrictInt], Field(min_length=2, max_length=2)]
    calib: ManifestCalib
    rig_ranges: dict[str, list[float]] | None = None
    classes: dict[str, str] | None = None
    encoding: dict[str, str] | None = None
    split: dict[str, list[str]]
    velodyne: StrictBool = False

    def body(self) -> dict[str, Any]:
        """The file's content (written with sorted keys: the same bytes as ever)."""
        return self.model_dump(mode="json", exclude_unset=True)


def read_manifest(root: Path) -> Manifest:
    """Load ``root/manifest.json``; DataError naming it if missing or malformed.

    The split's names must be synth sample names (``NNNNNN_10``): they become file paths, so a
    hostile manifest must not point outside the folder.
    """
    path = Path(root) / MANIFEST
    if not path.is_file():
        raise DataError(
            "no manifest.json: not a data set made by 'spdnnc data synth'",
            Location(str(path)),
            hint="run 'spdnnc data synth --out DIR' first",
        )
    data = read_json(path, "manifest", MAX_MANIFEST_BYTES)
    try:
        manifest = Manifest.model_validate(data)
    except ValidationError as exc:
        raise DataError(f"malformed manifest ({problem(exc)})", Location(str(path))) from None
    names = [name for part in manifest.split.values() for name in part]
    bad = next((n for n in names if not _SYNTH_NAME.fullmatch(n)), None)
    if bad is not None:
        raise DataError(
            f"malformed manifest: sample name {json.dumps(bad)[:80]} is not of the form NNNNNN_10",
            Location(str(path)),
        )
    _check_disjoint(manifest.split, path)
    return manifest


def _check_disjoint(split: dict[str, list[str]], path: Path) -> None:
    """Refuse a sample listed twice in a split, or in two splits (test data seen in training)."""
    seen: dict[str, str] = {}
    for part, names in split.items():
        for name in names:
            if name in seen:
                where = (
                    f"twice in '{part}'"
                    if seen[name] == part
                    else f"in both '{seen[name]}' and '{part}'"
                )
                raise DataError(
                    f"malformed manifest: sample {name} is listed {where}",
                    Location(str(path)),
                    hint="each sample belongs to one split, once; re-make the data set with "
                    "'spdnnc data synth'",
                )
            seen[name] = part
