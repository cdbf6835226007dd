"""``spdnnc data targets``: stereo targets and LIDAR-like ground truth for a whole data set.

Writes, beside the image folders of a synth or real KITTI stereo folder (sources.py),
``disp_raw/`` and ``disp_post/`` (SGBM raw and post-processed disparity, 16-bit px·256,
0 = invalid) and, for synth folders only, ``lidar/`` (the exact depth sampled on 64 scan lines
as a Velodyne HDL-64E sees it, 16-bit m·256, 0 = no return; KITTI's ``disp_occ_0`` already is
LIDAR ground truth). Each file is written atomically and samples whose files all exist are
skipped, so an interrupted run can simply be repeated.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, StrictInt, ValidationError

from ...errors import DataError, Location
from ..workers import imap_progress
from .io import (
    atomic_write_json,
    image_size,
    read_png16,
    read_rgb,
    remove_stale_temporaries,
    write_png16,
)
from .kitti import read_stereo_calib
from .layout import MAX_SETTINGS_BYTES, TARGET_SETTINGS, read_json
from .sources import DataSource, open_source
from .stereo import SgbmParams, default_max_disp, post_disparity, raw_disparity
from .velodyne import LIDAR_ELEVATION_DEG, LIDAR_LINES, LIDAR_RANGE


def lidar_scan(
    depth: np.ndarray, focal: float, cx: float, cy: float, lines: int = LIDAR_LINES
) -> np.ndarray:
    """Sparse depth (H,W): ``depth`` kept only where one of ``lines`` scan lines crosses a column.

    A laser at elevation e meets column u (azimuth phi = atan((u - cx)/f)) at the image row
    v = cy - f·tan(e)/cos(phi): the curved scan lines of KITTI's projected Velodyne.
    """
    h, w = depth.shape
    elevation = np.deg2rad(np.linspace(*LIDAR_ELEVATION_DEG, lines))  # (L,)
    phi = np.arctan((np.arange(w) - cx) / focal)  # (W,)
    rows = np.rint(cy - focal * np.tan(elevation)[:, None] / np.cos(phi)[None, :])  # (L,W)
    cols = np.broadcast_to(np.arange(w)[None, :], rows.shape)
    keep = (rows >= 0) & (rows < h)
    r, c = rows[keep].astype(np.int64), cols[keep]
    out = np.zeros_like(depth, dtype=np.float32)
    values = depth[r, c]
    ok = (values > 0) & (values <= LIDAR_RANGE)
    out[r[ok], c[ok]] = values[ok]
    return out


@dataclass(frozen=True)
class TargetJob:
    """One sample's inputs and outputs (picklable, for the worker processes)."""

    name: str
    left: Path
    right: Path
    calib: Path
    cameras: tuple[int, int]
    depth: Path | None  # exact depth to sample LIDAR-like (synth), None: no lidar/ target
    outs: dict[str, Path]  # target folder -> output PNG
    max_disp: int | None
    skip_bad: bool


def make_targets(job: TargetJob) -> str:
    """Write the sample's targets; returns 'written', 'kept' (all existed) or 'skipped' (bad)."""
    if all(p.exists() for p in job.outs.values()):
        return "kept"
    try:
        left = read_rgb(job.left)
        right = read_rgb(job.right)
        depth = read_png16(job.depth) if job.depth is not None else None
        calib = read_stereo_calib(job.calib, job.cameras)
    except DataError:
        if job.skip_bad:
            return "skipped"
        raise
    params = SgbmParams(max_disp=job.max_disp or default_max_disp(left.shape[1]))
    try:
        raw = raw_disparity(left, right, params)
        post = post_disparity(left, right, params)
    except ValueError as exc:  # shapes differ, image narrower than the disparity range
        if job.skip_bad:
            return "skipped"
        raise DataError(str(exc), Location(str(job.left))) from None
    write_png16(job.outs["disp_raw"], raw)
    write_png16(job.outs["disp_post"], post)
    if depth is not None:
        write_png16(job.outs["lidar"], lidar_scan(depth, calib.focal, calib.cx, calib.cy))
    return "written"


def dataset_jobs(source: DataSource, max_disp: int | None, skip_bad: bool) -> list[TargetJob]:
    """One job per sample of ``source`` (synth: the manifest's; KITTI: every frame)."""
    jobs = []
    for name in source.names():
        sample = source.samples[name]
        jobs.append(
            TargetJob(
                name=name,
                left=sample.left,
                right=sample.right,
                calib=source.calib_path(name),
                cameras=source.cameras,
                depth=source.map_path(name, "exact") if source.writes_lidar else None,
                outs={f: source.root / f / f"{name}.png" for f in source.target_folders},
                max_disp=max_disp,
                skip_bad=skip_bad,
            )
        )
    return jobs


def folder_max_disp(source: DataSource) -> int | None:
    """The default disparity range of a folder: 12 % of the width of its first readable left
    image (see :func:`stereo.default_max_disp`); None if no image can be read."""
    for name in source.names():
        try:
            _, width = image_size(source.samples[name].left)
        except DataError:
            continue
        return default_max_disp(width)
    return None


class TargetSettings(BaseModel):
    """``targets.json``: the disparity range the folder's targets were made with (None, as
    older versions wrote for the default: this folder's default range)."""

    model_config = ConfigDict(frozen=True)

    max_disp: Annotated[StrictInt, Field(ge=16)] | None


def _check_settings(root: Path, max_disp: int, default: int) -> None:
    """Record the resolved disparity range; refuse to resume a folder made with another one,
    which would silently mix targets of two ranges. ``default`` is this folder's default range
    (what a ``targets.json`` of an older version that says null meant)."""
    path = root / TARGET_SETTINGS
    if path.exists():
        try:
            old = TargetSettings.model_validate(
                read_json(path, "target settings", MAX_SETTINGS_BYTES)
            )
        except ValidationError:
            raise DataError(
                "malformed target settings (max_disp must be a whole number of at least 16)",
                Location(str(path)),
                hint=f"delete the target folders and {TARGET_SETTINGS} to remake them",
            ) from None
        was = default if old.max_disp is None else old.max_disp
        if was != max_disp:
            keep = f"pass --max-disp {was}" + (" (or leave it out)" if was == default else "")
            raise DataError(
                f"the targets here were made with --max-disp {was}, this run asks for {max_disp}",
                Location(str(path)),
                hint=f"{keep} to resume, or delete the target folders and {TARGET_SETTINGS} "
                "to remake them",
            )
        if old.max_disp == max_disp:
            return
    atomic_write_json(path, TargetSettings(max_disp=max_disp).model_dump())


def make_dataset_targets(
    root: Path | DataSource,
    max_disp: int | None = None,
    skip_bad: bool = False,
    jobs: int = 1,
    desc: str | None = None,
) -> dict[str, int]:
    """Targets for every sample of ``root`` (a folder, or a source already opened); returns
    counts of written/kept/skipped samples. ``desc`` labels a progress bar."""
    source = open_source(root)
    default = folder_max_disp(source)
    resolved = default if max_disp is None else max_disp
    if resolved is not None:  # None: no image readable, every sample fails or is skipped
        _check_settings(source.root, resolved, resolved if default is None else default)
    todo = dataset_jobs(source, resolved, skip_bad)
    remove_stale_temporaries(source.root, source.target_folders)
    counts = {"written": 0, "kept": 0, "skipped": 0}
    # A DataError raised in a worker arrives here intact (SpdnnError pickles its location).
    for outcome in imap_progress(make_targets, todo, jobs, desc, len(todo), chunksize=2):
        counts[outcome] += 1
    return counts
