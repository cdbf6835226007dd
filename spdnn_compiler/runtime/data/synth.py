"""``spdnnc data synth``: render a KITTI-stereo-2015-like synthetic data set.

Layout of ``DIR`` (``NNNNNN_10.png`` per sample, KITTI naming)::

    manifest.json           seed, size, calibration, classes, 70/20/10 split
    image_2/  image_3/      left / right colour views (8-bit RGB)
    disp_occ_0/ disp_noc_0/ exact disparity, all / non-occluded pixels (16-bit, px·256, 0 = sky)
    depth/                  exact z-depth (16-bit, m·256, 0 = sky)
    semantic/               class id per pixel (8-bit, see classes.py)
    calib_cam_to_cam/       NNNNNN.txt with P_rect_02 / P_rect_03

Sample ``i`` is drawn from ``Generator(PCG64(seed + i))`` only, so a re-run of an interrupted
``synth`` re-creates exactly the missing files (each written atomically) and skips the rest.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import DataError, Location
from . import classes as C
from .camera import Rig, depth_to_disparity
from .io import (
    atomic_write_bytes,
    atomic_write_json,
    encode_png,
    remove_stale_temporaries,
    to_png16,
)
from .kitti import StereoCalib, calib_text
from .render import render
from .scene import random_scene
from .textures import textures

MANIFEST = "manifest.json"
FOLDERS = ("image_2", "image_3", "disp_occ_0", "disp_noc_0", "depth", "semantic")
NOISE_SIGMA = 1.5 / 255.0  # sensor noise, independent in the two views


def sample_name(index: int) -> str:
    """KITTI 2015 file stem of sample ``index``: ``000007_10``."""
    return f"{index:06d}_10"


def split(count: int, seed: int) -> dict[str, list[str]]:
    """Seeded 70/20/10 train/val/test split of the sample names."""
    return split_names([sample_name(i) for i in range(count)], seed)


def split_names(names: list[str], seed: int) -> dict[str, list[str]]:
    """70/20/10 split: ``names`` permuted by PCG64(seed); first 70 % train, next 20 % val."""
    count = len(names)
    order = np.random.Generator(np.random.PCG64(seed)).permutation(count)
    n_train, n_val = round(0.7 * count), round(0.2 * count)
    names = [names[int(i)] for i in order]
    return {
        "train": sorted(names[:n_train]),
        "val": sorted(names[n_train : n_train + n_val]),
        "test": sorted(names[n_train + n_val :]),
    }


def manifest(count: int, seed: int, rig: Rig) -> dict[str, Any]:
    """The manifest of a synthetic data set (deterministic: same arguments, same bytes)."""
    return {
        "format": "spdnn-synth-kitti2015",
        "version": 1,
        "seed": seed,
        "count": count,
        "size": [rig.height, rig.width],
        "calib": {
            "focal": rig.focal,
            "baseline": rig.baseline,
            "cx": rig.cx,
            "cy": rig.cy,
            "camera_height": rig.camera_height,
        },
        "classes": {str(k): v for k, v in C.CLASSES.items()},
        "encoding": {"disparity": "uint16 px*256, 0 invalid", "depth": "uint16 m*256, 0 invalid"},
        "split": split(count, seed),
    }


def read_manifest(root: Path) -> dict[str, Any]:
    """Load ``root/manifest.json``; DataError naming it if missing or malformed."""
    path = Path(root) / MANIFEST
    if not path.is_file():
        raise DataError(
            "no manifest.json: not a data set made by 'spdnnc data synth'",
            Location(str(path)),
            hint="run 'spdnnc data synth --out DIR' first",
        )
    try:
        data = json.loads(path.read_text())
        _ = data["split"], data["calib"]["focal"], data["size"]
    except (ValueError, KeyError, TypeError) as exc:
        raise DataError(f"malformed manifest ({exc})", Location(str(path))) from None
    return data


def render_sample(index: int, seed: int, rig: Rig) -> dict[str, np.ndarray]:
    """All arrays of sample ``index``: left/right uint8 RGB, depth, disparities, labels."""
    rng = np.random.Generator(np.random.PCG64(seed + index))
    scene = random_scene(rng, rig.camera_height)
    # Sensor noise: two windows at random offsets into a fixed Gaussian bank (independent views,
    # deterministic, and ~20x cheaper than drawing 2·H·W normals per sample).
    bank = _noise_bank()
    size = rig.height * rig.width
    offsets = rng.integers(0, bank.size - size, 2)
    noise = np.stack([bank[o : o + size] for o in offsets]).reshape(2, rig.height, rig.width, 1)
    left, right = render(scene, rig, (0.0, rig.baseline), noise)
    disp = depth_to_disparity(left.depth, rig.focal, rig.baseline)  # (H,W), 0 = sky
    disp_r = depth_to_disparity(right.depth, rig.focal, rig.baseline)
    # Non-occluded: the point is seen by the right camera at column u - d with the same disparity.
    cols = np.arange(rig.width)[None, :] - disp
    ur = np.rint(cols).astype(np.int64)
    inside = (ur >= 0) & (disp > 0)
    seen = np.take_along_axis(disp_r, np.clip(ur, 0, rig.width - 1), 1)
    noc = np.where(inside & (np.abs(seen - disp) < 1.0), disp, 0.0)
    return {
        "image_2": (left.rgb * 255.0 + 0.5).astype(np.uint8),
        "image_3": (right.rgb * 255.0 + 0.5).astype(np.uint8),
        "disp_occ_0": to_png16(disp),
        "disp_noc_0": to_png16(noc),
        "depth": to_png16(np.where(np.isfinite(left.depth), left.depth, 0.0)),
        "semantic": left.labels,
    }


@lru_cache(maxsize=1)
def _noise_bank() -> np.ndarray:
    """4M float32 N(0, NOISE_SIGMA) samples from a fixed seed (same on every machine)."""
    rng = np.random.Generator(np.random.PCG64(20240601))
    return rng.standard_normal(1 << 22, dtype=np.float32) * np.float32(NOISE_SIGMA)


def sample_paths(root: Path, index: int) -> dict[str, Path]:
    """Every file sample ``index`` owns (images, maps, calibration)."""
    name = sample_name(index)
    paths = {folder: root / folder / f"{name}.png" for folder in FOLDERS}
    paths["calib"] = root / "calib_cam_to_cam" / f"{index:06d}.txt"
    return paths


def _make(args: tuple[Path, int, int, Rig]) -> bool:
    """Render and write sample ``index`` unless all its files exist; True if it was written."""
    root, index, seed, rig = args
    paths = sample_paths(root, index)
    if all(p.exists() for p in paths.values()):
        return False
    arrays = render_sample(index, seed, rig)
    for folder, array in arrays.items():
        atomic_write_bytes(paths[folder], encode_png(array))
    calib = calib_text(rig.focal, rig.baseline, rig.cx, rig.cy, (rig.height, rig.width))
    atomic_write_bytes(paths["calib"], calib.encode())
    return True


def generate(
    out: Path,
    count: int,
    seed: int = 0,
    size: tuple[int, int] = (160, 528),
    jobs: int = 1,
    progress: Callable[[int], None] | None = None,
) -> int:
    """Write ``count`` samples into ``out``; returns how many were (re-)written."""
    out = Path(out)
    rig = Rig.kitti(*size)
    wanted = manifest(count, seed, rig)
    path = out / MANIFEST
    if not path.exists() and out.is_dir() and any(out.iterdir()):
        # Without our manifest the folder is someone else's (a real KITTI set, say): never
        # write into it, or its images would be silently replaced.
        raise DataError(
            "the folder is not empty and holds no synthetic data set (no manifest.json)",
            Location(str(out)),
            hint="give --out a new or empty folder",
        )
    if path.exists():
        old = read_manifest(out)
        if (old.get("seed"), old.get("count"), old.get("size")) != (seed, count, list(size)):
            raise DataError(
                f"the folder holds a different data set (seed {old.get('seed')}, count "
                f"{old.get('count')}, size {old.get('size')})",
                Location(str(path)),
                hint="use a new --out folder, or the same --seed/--count/--size to resume",
            )
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DataError(f"cannot create the folder ({exc.strerror})", Location(str(out))) from None
    remove_stale_temporaries(out, (".", *FOLDERS, "calib_cam_to_cam"))
    atomic_write_json(path, wanted)
    tasks = [(out, i, seed, rig) for i in range(count)]
    written = 0
    if jobs <= 1:
        for task in tasks:
            written += _make(task)
            if progress:
                progress(1)
        return written
    # Build the textures and the noise bank once here: forked workers inherit them instead of
    # rebuilding them each.
    textures()
    _noise_bank()
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        # A DataError raised in a worker arrives here intact (SpdnnError pickles its location).
        for done in pool.map(_make, tasks, chunksize=4):
            written += done
            if progress:
                progress(1)
    return written


def default_jobs() -> int:
    """Worker processes for synth/targets: the CPUs this process may use."""
    return max(len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1, 1)


__all__ = ["StereoCalib", "generate", "read_manifest", "render_sample", "sample_name", "split"]
