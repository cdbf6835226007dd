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
from .camera import disparity_to_depth
from .io import read_png16
from .kitti import KittiStereo, StereoCalib, StereoSample, has_stereo_images, read_stereo_calib
from .synth import MANIFEST, read_manifest, split_names

KITTI_SPLIT_SEED = 0
LAYOUT_HINT = (
    "expected manifest.json (a 'spdnnc data synth' folder), or a KITTI stereo folder: 2015 "
    "image_2/ image_3/ disp_occ_0/ disp_noc_0/ calib_cam_to_cam/, 2012 colored_0/ colored_1/ "
    "(or image_0/ image_1/) disp_occ/ disp_noc/ calib/"
)


@dataclass(frozen=True)
class MapSpec:
    """Where one per-sample map lives, how it is encoded, and whether it is sparse."""

    folder: str
    kind: Literal["disparity", "depth"]
    sparse: bool


# Targets written by ``data targets`` (both layouts).
_TARGET_MAPS = {
    "raw": MapSpec("disp_raw", "disparity", False),
    "post": MapSpec("disp_post", "disparity", False),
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
        return self.calib_dir / f"{name.split('_')[0]}.txt"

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


def open_source(root: Path) -> DataSource:
    """Detect the layout of ``root``: synth (manifest.json), KITTI stereo, or a DataError."""
    root = Path(root)
    if not root.is_dir():
        raise DataError("data folder not found", Location(str(root)), hint=LAYOUT_HINT)
    if (root / MANIFEST).is_file():
        return _synth_source(root)
    if has_stereo_images(root) or has_stereo_images(root / "training"):
        return _kitti_source(root)
    raise DataError(
        "not a data folder: no manifest.json and no KITTI stereo image folder",
        Location(str(root)),
        hint=LAYOUT_HINT,
    )


def _synth_source(root: Path) -> DataSource:
    """A ``spdnnc data synth`` folder (KITTI 2015 naming plus depth/, semantic/, lidar/)."""
    manifest = read_manifest(root)
    split = {part: sorted(names) for part, names in manifest["split"].items()}
    samples = {}
    for name in sorted(n for part in split.values() for n in part):
        file = f"{name}.png"
        samples[name] = StereoSample(
            name=name,
            left=root / "image_2" / file,
            right=root / "image_3" / file,
            disp_occ=root / "disp_occ_0" / file,
            disp_noc=root / "disp_noc_0" / file,
            calib=root / "calib_cam_to_cam" / f"{name.split('_')[0]}.txt",
        )
    maps = {
        **_TARGET_MAPS,
        "exact": MapSpec("depth", "depth", False),
        "lidar": MapSpec("lidar", "depth", True),
    }
    return DataSource(
        root=root,
        layout="synth",
        split=split,
        samples=samples,
        disp_folder="disp_occ_0",
        calib_dir=root / "calib_cam_to_cam",
        cameras=(2, 3),
        maps=maps,
        target_folders=("disp_raw", "disp_post", "lidar"),
        seg_folder="semantic",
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
    has_seg = (stereo.root / "semantic").is_dir()
    return DataSource(
        root=stereo.root,
        layout="kitti",
        split=split_names(sorted(samples), KITTI_SPLIT_SEED),
        samples=samples,
        disp_folder=stereo.disp_folders[0],
        calib_dir=stereo.calib_dir,
        cameras=stereo.cameras,
        maps={**_TARGET_MAPS, "exact": truth, "lidar": truth},
        target_folders=("disp_raw", "disp_post"),
        seg_folder="semantic" if has_seg else None,
    )
