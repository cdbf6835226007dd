"""``spdnnc data synth``: render a KITTI-stereo-2015-like synthetic data set.

The folder layout (KITTI 2015 names plus ``depth/``, ``semantic/`` and ``manifest.json``) is
spelled in layout.py and described in docs/data.md.

Sample ``i`` is drawn only from its own stream, :func:`sample_rng` (``seed``, ``i``), so a re-run
of an interrupted ``synth`` re-creates exactly the missing files (each written atomically) and
skips the rest. Version 3 keys the stream by the pair (child ``i`` of ``SeedSequence(seed)``), so
no two seeds share a scene; version 2 drew it from ``seed + i`` (294 of seed 1's 300 scenes were
in seed 7's 4,400) and is kept to reproduce the folders made with it byte for byte.
"""

from __future__ import annotations

from collections.abc import Iterator
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import DataError, Location
from ..workers import imap_progress
from . import classes as C
from . import layout
from .camera import (
    CAMERA_HEIGHT_RANGE,
    FOCAL_SCALE_RANGE,
    PITCH_DEG_RANGE,
    Rig,
    depth_to_disparity,
)
from .io import (
    PNG16_SCALE,
    atomic_write_bytes,
    atomic_write_json,
    encode_png,
    remove_stale_temporaries,
    to_png16,
)
from .kitti import calib_text
from .layout import (
    MANIFEST,
    SYNTH_FOLDERS,
    SYNTH_FORMAT,
    Manifest,
    ManifestCalib,
    read_manifest,
    sample_name,
)
from .limits import MAX_COUNT, MAX_SIZE, MIN_SIZE, SYNTH_VERSIONS
from .look import Develop, random_photo
from .places import random_place
from .raycast import render
from .scene import random_scene
from .textures import textures
from .velodyne import object_calib_text, simulated_scan

# 2: randomised look, camera processing and rig (docs/data.md, "Randomisation"), sample i drawn
# from seed + i; 3: the same world, sample i from its own (seed, i) stream ("Seeds and streams");
# 4: that stream, and the world of places.py (streets, plazas, facades; wide skies).
VERSION = SYNTH_VERSIONS[-1]  # what a new folder gets
LEGACY_STREAMS = 2  # the last version whose sample i is drawn from PCG64(seed + i)
PLACES_WORLD = 4  # the first version that renders places.py's world


def sample_rng(seed: int, index: int, version: int = VERSION) -> np.random.Generator:
    """The only random stream of sample ``index`` of a ``seed``'s data set.

    Version 3 on: child ``index`` of ``SeedSequence(seed)`` (numpy's spawn key, appended to the
    seed's words after they are padded to the pool), so distinct (seed, index) pairs never share
    a stream. Version 2: ``PCG64(seed + index)``, which scene ``index + 1`` of the seed below
    also used.
    """
    if version <= LEGACY_STREAMS:
        return np.random.Generator(np.random.PCG64(seed + index))
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(index,))))


def manifest(
    count: int, seed: int, rig: Rig, velodyne: bool = False, version: int = VERSION
) -> Manifest:
    """The manifest of a synthetic data set (deterministic: same arguments, same bytes).

    ``calib`` is the nominal rig; each sample's own (focal, camera height, pitch) is in its
    calibration file, drawn within ``rig_ranges``. ``velodyne``: the samples also have a
    simulated scan (the key is absent otherwise, so older folders keep their bytes).
    """
    calib = ManifestCalib(
        focal=rig.focal,
        baseline=rig.baseline,
        cx=rig.cx,
        cy=rig.cy,
        camera_height=rig.camera_height,
    )
    ranges = {
        "camera_height_m": list(CAMERA_HEIGHT_RANGE),
        "pitch_deg": list(PITCH_DEG_RANGE),
        "focal": [rig.focal * FOCAL_SCALE_RANGE[0], rig.focal * FOCAL_SCALE_RANGE[1]],
    }
    made = Manifest(
        format=SYNTH_FORMAT,
        version=version,
        seed=seed,
        count=count,
        size=[rig.height, rig.width],
        calib=calib,
        rig_ranges=ranges,
        classes={str(k): v for k, v in C.CLASSES.items()},
        encoding={"disparity": "uint16 px*256, 0 invalid", "depth": "uint16 m*256, 0 invalid"},
        split=layout.synth_split(count, seed),
    )
    return made.model_copy(update={"velodyne": True}) if velodyne else made


def render_sample(index: int, seed: int, rig: Rig, version: int = VERSION) -> dict[str, np.ndarray]:
    """All arrays of sample ``index``: left/right uint8 RGB, depth, disparities, labels."""
    return render_sample_rig(index, seed, rig, version)[0]


def render_sample_rig(
    index: int, seed: int, rig: Rig, version: int = VERSION
) -> tuple[dict[str, np.ndarray], Rig]:
    """:func:`render_sample` plus the sample's own rig (random height, pitch and focal)."""
    rng = sample_rng(seed, index, version)
    rig = rig.jittered(rng)
    if version >= PLACES_WORLD:
        scene = random_place(rng, rig.camera_height)
    else:
        scene = random_scene(rng, rig.camera_height)
    photo = random_photo(rng)
    # Sensor noise: two windows at random offsets into a fixed Gaussian bank (independent views,
    # deterministic, and ~20x cheaper than drawing 2·H·W normals per sample).
    bank = _noise_bank()
    size = rig.height * rig.width
    offsets = rng.integers(0, bank.size - size, 2)
    noise = np.stack([bank[o : o + size] for o in offsets]).reshape(2, rig.height, rig.width, 1)
    left, right = render(scene, rig, (0.0, rig.baseline), Develop(photo, noise))
    disp = depth_to_disparity(left.depth, rig.focal, rig.baseline)  # (H,W), 0 = sky
    disp_r = depth_to_disparity(right.depth, rig.focal, rig.baseline)
    # Non-occluded: the point is seen by the right camera at column u - d with the same disparity.
    cols = np.arange(rig.width)[None, :] - disp
    ur = np.rint(cols).astype(np.int64)
    inside = (ur >= 0) & (disp > 0)
    seen = np.take_along_axis(disp_r, np.clip(ur, 0, rig.width - 1), 1)
    noc = np.where(inside & (np.abs(seen - disp) < 1.0), disp, 0.0)
    arrays = {
        "image_2": (left.rgb * 255.0 + 0.5).astype(np.uint8),
        "image_3": (right.rgb * 255.0 + 0.5).astype(np.uint8),
        "disp_occ_0": to_png16(disp),
        "disp_noc_0": to_png16(noc),
        "depth": to_png16(np.where(np.isfinite(left.depth), left.depth, 0.0)),
        "semantic": left.labels,
    }
    return arrays, rig


@lru_cache(maxsize=1)
def _noise_bank() -> np.ndarray:
    """4M float32 standard normal samples from a fixed seed (same on every machine)."""
    rng = np.random.Generator(np.random.PCG64(20240601))
    return rng.standard_normal(1 << 22, dtype=np.float32)


def sample_paths(root: Path, index: int, velodyne: bool = False) -> dict[str, Path]:
    """Every file sample ``index`` owns (images, maps, calibration; the scan and its
    object-layout calibration with ``velodyne``)."""
    name = sample_name(index)
    paths = {folder: root / folder / f"{name}.png" for folder in SYNTH_FOLDERS}
    paths["calib"] = root / layout.CALIB / layout.calib_name(name)
    if velodyne:
        paths["velodyne"] = root / layout.VELODYNE / f"{name}.bin"
        paths["velo_calib"] = root / layout.VELO_CALIB / f"{name}.txt"
    return paths


Task = tuple[Path, int, int, Rig, bool, int]  # root, index, seed, rig, velodyne, version


def _make(args: Task) -> bool:
    """Render and write sample ``index`` unless all its files exist; True if it was written."""
    root, index, seed, rig, velodyne, version = args
    paths = sample_paths(root, index, velodyne)
    if all(p.exists() for p in paths.values()):
        return False
    arrays, own = render_sample_rig(index, seed, rig, version)
    for folder, array in arrays.items():
        atomic_write_bytes(paths[folder], encode_png(array))
    calib = calib_text(
        own.focal,
        own.baseline,
        own.cx,
        own.cy,
        (own.height, own.width),
        own.camera_height,
        float(np.rad2deg(own.pitch)),
    )
    atomic_write_bytes(paths["calib"], calib.encode())
    if velodyne:
        depth = np.where(arrays["depth"] > 0, arrays["depth"] / PNG16_SCALE, 0.0)  # as stored
        scan = simulated_scan(depth, own.focal, own.cx, own.cy)
        atomic_write_bytes(paths["velodyne"], scan.tobytes())
        text = object_calib_text(own.focal, own.cx, own.cy, own.baseline)
        atomic_write_bytes(paths["velo_calib"], text.encode())
    return True


def generate(
    out: Path,
    count: int,
    seed: int = 0,
    size: tuple[int, int] = (160, 528),
    jobs: int = 1,
    desc: str | None = None,
    velodyne: bool = False,
    version: int | None = None,
) -> int:
    """Write ``count`` samples into ``out``; returns how many were (re-)written.

    ``jobs`` worker processes (capped, see workers.py); ``desc`` labels a progress bar.
    ``velodyne``: also a simulated scan per sample (kept on when the folder already has them).
    ``version`` of the synthesiser (SYNTH_VERSIONS); None: the folder's own when it resumes one
    of a known version, else the latest (:data:`VERSION`).
    """
    out = Path(out)
    _check_arguments(count, size, version)
    rig = Rig.kitti(*size)
    path = out / MANIFEST
    old = read_manifest(out) if path.exists() else None
    if old is not None and old.velodyne:
        velodyne = True
    if version is None:
        known = old is not None and old.version in SYNTH_VERSIONS
        version = old.version if old is not None and known and old.version else VERSION
    wanted = manifest(count, seed, rig, velodyne, version)
    _check_resumable(out, old, (version, seed, count, list(size)))
    folders = (".", *SYNTH_FOLDERS, layout.CALIB, layout.VELODYNE, layout.VELO_CALIB)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DataError(f"cannot create the folder ({exc.strerror})", Location(str(out))) from None
    remove_stale_temporaries(out, folders)
    atomic_write_json(path, wanted.body())
    if jobs > 1:
        # Build the textures and the noise bank once here: forked workers inherit them instead
        # of rebuilding them each.
        textures()
        _noise_bank()
    tasks = _tasks(out, count, seed, rig, velodyne, version)
    results = imap_progress(_make, tasks, jobs, desc, count, chunksize=4)
    return sum(results)


def _check_resumable(out: Path, old: Manifest | None, mine: tuple[Any, ...]) -> None:
    """DataError unless ``out`` is new, empty, or holds the data set ``mine`` (version, seed,
    count, size) whose manifest is ``old``."""
    if old is None and out.is_dir() and any(out.iterdir()):
        # Without our manifest the folder is someone else's (a real KITTI set, say): never
        # write into it, or its images would be silently replaced.
        raise DataError(
            "the folder is not empty and holds no synthetic data set (no manifest.json)",
            Location(str(out)),
            hint="give --out a new or empty folder",
        )
    if old is not None:
        if (old.version, old.seed, old.count, old.size) != mine:
            raise DataError(
                f"the folder holds a different data set (version {old.version}, seed "
                f"{old.seed}, count {old.count}, size {old.size})",
                Location(str(out / MANIFEST)),
                hint="use a new --out folder, or the same --seed/--count/--size (and "
                "--synth-version) to resume it",
            )


def _tasks(
    out: Path, count: int, seed: int, rig: Rig, velodyne: bool, version: int
) -> Iterator[Task]:
    """The work items of :func:`generate`, made as they are consumed (never all at once)."""
    for index in range(count):
        yield out, index, seed, rig, velodyne, version


def _check_arguments(count: int, size: tuple[int, int], version: int | None) -> None:
    """ValueError for a count, size or version outside the supported range (the CLI checks
    them first)."""
    if version is not None and version not in SYNTH_VERSIONS:
        raise ValueError(f"version must be one of {SYNTH_VERSIONS}, got {version}")
    if not 1 <= count <= MAX_COUNT:
        raise ValueError(f"count must be from 1 to {MAX_COUNT:,}, got {count}")
    (h_lo, w_lo), (h_hi, w_hi) = MIN_SIZE, MAX_SIZE
    if not (h_lo <= size[0] <= h_hi and w_lo <= size[1] <= w_hi):
        raise ValueError(f"size must be from {h_lo}x{w_lo} to {h_hi}x{w_hi}, got {size}")


__all__ = [
    "VERSION",
    "generate",
    "manifest",
    "render_sample",
    "render_sample_rig",
    "sample_paths",
    "sample_rng",
]
