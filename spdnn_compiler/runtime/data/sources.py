"""The data-set folders that ``data targets``, ``data stats`` and the Dataset read, in one place.

:func:`open_source` detects the layout of a folder:

- ``manifest.json`` present: a ``spdnnc data synth`` folder. The split is the manifest's; the
  ground truth is the exact ``depth/`` (and the 64-line ``lidar/`` that ``data targets`` writes);
  segmentation maps are in ``semantic/``.
- otherwise a real KITTI stereo 2015 (``image_2``, ``image_3``, ``disp_occ_0``,
  ``calib_cam_to_cam``) or 2012 (``colored_0``/``image_0`` ..., ``disp_occ``, ``calib``) folder.
  The ground truth is the sparse LIDAR disparity ``disp_occ_0`` (depth = f·B/d, f and B from
  each frame's calibration), used for both "exact" and "lidar". The split is
  :func:`split_names` of the sorted sample names with seed 0 (70/20/10). KITTI ships no
  segmentation; class-id PNGs placed in ``semantic/`` are used if present.

Either way ``data targets`` writes ``disp_raw/`` and ``disp_post/`` beside the input folders.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Literal

import numpy as np

from ...errors import DataError, Location
from . import layout as L
from .camera import disparity_to_depth
from .io import read_png16
from .kitti import KittiStereo, StereoCalib, StereoSample, has_stereo_images, read_stereo_calib
from .layout import (
    CALIB,
    DEPTH,
    DISP_NOC,
    DISP_OCC,
    DISP_POST,
    DISP_RAW,
    LEFT,
    LIDAR,
    MANIFEST,
    RIGHT,
    SEMANTIC,
    calib_name,
    read_manifest,
    split_names,
)

KITTI_SPLIT_SEED = 0
LAYOUT_HINT = (
    f"expected {MANIFEST} (a 'spdnnc data synth' folder), or a KITTI stereo folder: 2015 "
    f"{LEFT}/ {RIGHT}/ {DISP_OCC}/ {DISP_NOC}/ {CALIB}/, 2012 {L.LEFT_2012_COLOUR}/ "
    f"{L.RIGHT_2012_COLOUR}/ (or {L.LEFT_2012_GRAY}/ {L.RIGHT_2012_GRAY}/) {L.DISP_OCC_2012}/ "
    f"{L.DISP_NOC_2012}/ {L.CALIB_2012}/"
)


@dataclass(frozen=True)
class MapSpec:
    """Where one per-sample map lives, how it is encoded, and whether it is sparse."""

    folder: str
    kind: Literal["disparity", "depth"]
    sparse: bool


# Targets written by ``data targets`` (both layouts).
_TARGET_MAPS = {
    "raw": MapSpec(DISP_RAW, "disparity", False),
    "post": MapSpec(DISP_POST, "disparity", False),
}


@dataclass(frozen=True)
class DataSource:
    """A folder of rectified stereo samples with its split, maps and calibration."""

    root: Path
    layout: Literal["synth", "kitti"]
    split: dict[str, list[str]]
    samples: dict[str, StereoSample]
    disp_folder: str  # ground-truth disparity
    calib_dir: Path
    cameras: tuple[int, int]
    maps: dict[str, MapSpec]  # raw, post, exact, lidar
    target_folders: tuple[str, ...]  # what ``data targets`` writes
    seg_folder: str | None  # 8-bit class ids, or None when the layout has none

    @property
    def writes_lidar(self) -> bool:
        """True if ``data targets`` also samples the exact depth on 64 scan lines."""
        return "lidar" in self.target_folders

    def names(self, split: str | None = None) -> list[str]:
        """Sorted sample names of ``split`` (all samples if None); DataError if unknown."""
        if split is None:
            return sorted(self.samples)
        if split not in self.split:
            where = self.root / MANIFEST if self.layout == "synth" else self.root
            raise DataError(
                f"unknown split '{split}' (have {', '.join(self.split)})", Location(str(where))
            )
        return list(self.split[split])

    def map_path(self, name: str, key: str) -> Path:
        """The PNG of map ``key`` (raw, post, exact or lidar) of sample ``name``."""
        return self.root / self.maps[key].folder / f"{name}.png"

    def disparity_path(self, name: str) -> Path:
        """The ground-truth disparity PNG of ``name`` (``disp_occ_0``; KITTI 2012: ``disp_occ``)."""
        return self.root / self.disp_folder / f"{name}.png"

    def calib_path(self, name: str) -> Path:
        """The calibration file of sample ``name`` (KITTI: one per frame index)."""
        return self.calib_dir / calib_name(name)

    def calib(self, name: str) -> StereoCalib:
        """Focal, baseline and principal point of sample ``name``."""
        return _read_calib(self.calib_path(name), self.cameras)

    def depth(self, name: str, key: str) -> np.ndarray:
        """Metric depth (H,W) float32 of map ``key``, 0 = invalid (disparity: f·B/d)."""
        values = read_png16(self.map_path(name, key))
        if self.maps[key].kind == "disparity":
            calib = self.calib(name)
            return disparity_to_depth(values, calib.focal, calib.baseline)
        return values

    def segmentation_path(self, name: str) -> Path:
        """The class-id PNG of ``name``; DataError with a hint if the layout has none."""
        return self.root / self.require_segmentation() / f"{name}.png"

    def require_segmentation(self) -> str:
        """The segmentation folder; DataError with a hint if the layout has none."""
        if self.seg_folder is None:
            raise DataError(
                "this KITTI stereo folder has no segmentation maps (KITTI ships none), so "
                "inputs='gray+seg' cannot be built",
                Location(str(self.root)),
                hint="use inputs='gray', or put 8-bit class-id PNGs (the CamVid ids of "
                "classes.py) in semantic/NNNNNN_10.png beside image_2/",
            )
        return self.seg_folder


@lru_cache(maxsize=4096)
def _read_calib(path: Path, cameras: tuple[int, int]) -> StereoCalib:
    """Cached :func:`read_stereo_calib` (a Dataset reads it for every item)."""
    return read_stereo_calib(path, cameras)


def open_source(root: str | Path | DataSource) -> DataSource:
    """Detect the layout of ``root``: synth (manifest.json), KITTI stereo, or a DataError.

    A :class:`DataSource` is returned as it is, so callers may hand on one already opened.
    """
    if isinstance(root, DataSource):
        return root
    root = Path(root)
    if not root.is_dir():
        raise DataError("data folder not found", Location(str(root)), hint=LAYOUT_HINT)
    if (root / MANIFEST).is_file():
        return _synth_source(root)
    if has_stereo_images(root) or has_stereo_images(root / L.TRAINING):
        return _kitti_source(root)
    raise DataError(
        "not a data folder: no manifest.json and no KITTI stereo image folder",
        Location(str(root)),
        hint=LAYOUT_HINT,
    )


def _synth_source(root: Path) -> DataSource:
    """A ``spdnnc data synth`` folder (KITTI 2015 naming plus depth/, semantic/, lidar/)."""
    manifest = read_manifest(root)
    split = {part: sorted(names) for part, names in manifest.split.items()}
    samples = {}
    for name in sorted(n for part in split.values() for n in part):
        file = f"{name}.png"
        samples[name] = StereoSample(
            name=name,
            left=root / LEFT / file,
            right=root / RIGHT / file,
            disp_occ=root / DISP_OCC / file,
            disp_noc=root / DISP_NOC / file,
            calib=root / CALIB / calib_name(name),
        )
    maps = {
        **_TARGET_MAPS,
        "exact": MapSpec(DEPTH, "depth", False),
        "lidar": MapSpec(LIDAR, "depth", True),
    }
    return DataSource(
        root=root,
        layout="synth",
        split=split,
        samples=samples,
        disp_folder=DISP_OCC,
        calib_dir=root / CALIB,
        cameras=(2, 3),
        maps=maps,
        target_folders=(DISP_RAW, DISP_POST, LIDAR),
        seg_folder=SEMANTIC,
    )


def _kitti_source(root: Path) -> DataSource:
    """A real KITTI stereo 2012/2015 folder: GT = sparse ``disp_occ``, seeded 70/20/10 split."""
    stereo = KittiStereo(root)
    if not stereo.samples:
        raise DataError(
            f"no *_10.png frames in {stereo.left_folder}/",
            Location(str(stereo.root / stereo.left_folder)),
            hint=LAYOUT_HINT,
        )
    samples = {s.name: s for s in stereo.samples}
    truth = MapSpec(stereo.disp_folders[0], "disparity", True)
    has_seg = (stereo.root / SEMANTIC).is_dir()
    return DataSource(
        root=stereo.root,
        layout="kitti",
        split=split_names(sorted(samples), KITTI_SPLIT_SEED),
        samples=samples,
        disp_folder=stereo.disp_folders[0],
        calib_dir=stereo.calib_dir,
        cameras=stereo.cameras,
        maps={**_TARGET_MAPS, "exact": truth, "lidar": truth},
        target_folders=(DISP_RAW, DISP_POST),
        seg_folder=SEMANTIC if has_seg else None,
    )
