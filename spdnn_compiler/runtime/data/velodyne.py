"""Velodyne scans projected into a camera: the KITTI depth benchmark's sparse depth maps.

A KITTI scan (``velodyne_points/data/NNNNNNNNNN.bin`` or ``training/velodyne/NNNNNN.bin``) is
float32 ``x, y, z, reflectance`` per point in the Velodyne frame (x forward, y left, z up). A
point goes into the image of camera 2 as monodepth2's ``generate_depth_map`` takes it:

    [u·z, v·z, z] = P_rect_02 · R_rect_00 · [R | T]_velo_to_cam · [x, y, z, 1]

(object layout: ``P2 · R0_rect · Tr_velo_to_cam``). The pixel is (round(u), round(v)), pixel
centres at integer coordinates as in the projection matrices; ``z`` (the third row, the camera's
z-depth) is the pixel's depth. Points at or behind the camera plane (z <= 0), off the image, not
finite or beyond what the 16-bit PNG holds (255.99 m) are dropped; when several points fall on
one pixel the nearest wins. Unlike monodepth2 no 1 is subtracted from the rounded coordinates
(a leftover of MATLAB's 1-based indices that shifts its maps one pixel up and left).

:func:`simulated_scan` makes a scan of a rendered depth map for ``data synth --velodyne``, so the
reader can be checked against exact truth.
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import DataError, Location
from ...fileio import read_bounded, special_kind
from .io import MAX_PIXELS, PNG16_MAX, PNG16_SCALE
from .kitti import read_calib

MAX_SCAN_BYTES = 32 << 20  # 2M points; a KITTI HDL-64E scan is ~1.9 MB (120,000 points)
POINT_BYTES = 16  # float32 x, y, z, reflectance
MAX_GT_DEPTH = PNG16_MAX / PNG16_SCALE  # 255.996 m: the deepest value a 16-bit PNG holds
# HDL-64E: 64 lasers from +2.0 deg to -24.8 deg elevation; KITTI's returns end near 120 m.
LIDAR_ELEVATION_DEG = (2.0, -24.8)
LIDAR_LINES = 64
LIDAR_RANGE = 120.0
# The synthetic Velodyne's mounting, KITTI-like: axes x forward, y left, z up, 0.27 m behind
# and 0.08 m above the camera; a rectifying rotation of half a degree about the vertical axis.
SYNTH_VELO_ROTATION = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
SYNTH_VELO_TRANSLATION = np.array([0.0, -0.08, -0.27])
_A = np.deg2rad(0.5)
SYNTH_RECT = np.array(
    [[np.cos(_A), 0.0, np.sin(_A)], [0.0, 1.0, 0.0], [-np.sin(_A), 0.0, np.cos(_A)]]
)


@dataclass(frozen=True)
class VeloCalib:
    """Velodyne to image: ``projection · rectify · velo_to_cam`` and the calib's image size."""

    projection: np.ndarray  # (3,4) P_rect_02 / P2
    rectify: np.ndarray  # (3,3) R_rect_00 / R0_rect
    velo_to_cam: np.ndarray  # (3,4) [R | T] / Tr_velo_to_cam
    image_size: tuple[int, int] | None  # (H, W) from S_rect_02; None in the object layout

    def matrix(self) -> np.ndarray:
        """The (3,4) matrix taking homogeneous Velodyne points to homogeneous pixels."""
        rect = np.eye(4)
        rect[:3, :3] = self.rectify
        velo = np.vstack([self.velo_to_cam, [0.0, 0.0, 0.0, 1.0]])
        return np.asarray(self.projection @ rect @ velo)


def read_raw_calib(cam_to_cam: Path, velo_to_cam: Path, camera: int = 2) -> VeloCalib:
    """The KITTI raw calibration of a drive's date folder (``calib_cam_to_cam.txt``:
    ``P_rect_0C``, ``R_rect_00``, ``S_rect_0C``; ``calib_velo_to_cam.txt``: ``R``, ``T``)."""
    cams, velo = read_calib(Path(cam_to_cam)), read_calib(Path(velo_to_cam))
    size = (
        cams.matrix((f"S_rect_0{camera}",), (1, 2))[0]
        if f"S_rect_0{camera}" in cams.lines
        else None
    )
    image_size = None
    if size is not None:
        width, height = size
        whole = width == int(width) and height == int(height)
        if not (whole and width >= 1 and height >= 1 and width * height <= MAX_PIXELS):
            number, text = cams.lines[f"S_rect_0{camera}"]
            raise DataError(
                f"S_rect_0{camera} must be a width and height in pixels, got {width:g} {height:g}",
                Location(str(cam_to_cam), number, text=text),
            )
        image_size = (int(height), int(width))
    rotation, translation = velo.matrix(("R",), (3, 3)), velo.matrix(("T",), (3, 1))
    return VeloCalib(
        projection=cams.matrix((f"P_rect_0{camera}",), (3, 4)),
        rectify=cams.matrix(("R_rect_00",), (3, 3)),
        velo_to_cam=np.hstack([rotation, translation]),
        image_size=image_size,
    )


def read_object_calib(path: Path, camera: int = 2) -> VeloCalib:
    """A KITTI object (or ``data synth --velodyne``) calibration: ``P2``, ``R0_rect``,
    ``Tr_velo_to_cam`` (no image size)."""
    calib = read_calib(Path(path))
    return VeloCalib(
        projection=calib.matrix((f"P{camera}",), (3, 4)),
        rectify=calib.matrix(("R0_rect",), (3, 3)),
        velo_to_cam=calib.matrix(("Tr_velo_to_cam",), (3, 4)),
        image_size=None,
    )


def object_calib_text(focal: float, cx: float, cy: float, baseline: float) -> str:
    """The object-layout calibration of a synth sample: its camera 2 and 3 and the synthetic
    Velodyne's mounting (``SYNTH_RECT``, ``SYNTH_VELO_ROTATION``, ``SYNTH_VELO_TRANSLATION``)."""

    def line(key: str, values: np.ndarray) -> str:
        return f"{key}: " + " ".join(f"{v:.12e}" for v in np.ravel(values))

    left = np.array([[focal, 0, cx, 0], [0, focal, cy, 0], [0, 0, 1, 0]], dtype=np.float64)
    right = left.copy()
    right[0, 3] = -focal * baseline
    velo = np.hstack([SYNTH_VELO_ROTATION, SYNTH_VELO_TRANSLATION[:, None]])
    rows = [line("P2", left), line("P3", right), line("R0_rect", SYNTH_RECT)]
    return "\n".join([*rows, line("Tr_velo_to_cam", velo)]) + "\n"


def read_scan(path: Path) -> np.ndarray:
    """The points (N,4) float32 of a Velodyne ``.bin``; DataError naming the file when it is
    missing, not a regular file, over ``MAX_SCAN_BYTES`` or not a whole number of points."""
    path = Path(path)
    where = Location(str(path))
    try:
        info = os.stat(path)
    except OSError as exc:
        raise DataError(f"cannot read the scan ({exc.strerror})", where) from None
    if not stat.S_ISREG(info.st_mode):
        raise DataError(f"not a scan file: it is {special_kind(info.st_mode)}", where)
    if info.st_size > MAX_SCAN_BYTES:
        raise DataError(
            f"the scan is {info.st_size:,} bytes, more than the {MAX_SCAN_BYTES:,} allowed "
            "(a KITTI scan is about 2 MB)",
            where,
        )
    data = read_bounded(path, MAX_SCAN_BYTES, "the scan")
    if len(data) % POINT_BYTES:
        raise DataError(
            f"not a Velodyne scan: {len(data):,} bytes is not a whole number of {POINT_BYTES}-byte "
            "points (float32 x, y, z, reflectance)",
            where,
        )
    return np.frombuffer(data, dtype="<f4").reshape(-1, 4)


def project(points: np.ndarray, matrix: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Sparse depth (H,W) float32 (0 = no point) of Velodyne ``points`` (N,4 or N,3) under the
    (3,4) ``matrix`` of :meth:`VeloCalib.matrix`; the nearest point wins each pixel."""
    height, width = size
    xyz = np.asarray(points, dtype=np.float64)[:, :3]
    with np.errstate(all="ignore"):  # hostile or far points overflow; they are dropped below
        image = xyz @ matrix[:, :3].T + matrix[:, 3]  # (N,3): u·z, v·z, z
        z = image[:, 2]
        u, v = np.rint(image[:, 0] / z), np.rint(image[:, 1] / z)
        keep = np.isfinite(u) & np.isfinite(v) & (z > 0) & (z <= MAX_GT_DEPTH)
        keep &= (u >= 0) & (u < width) & (v >= 0) & (v < height)
    index = v[keep].astype(np.int64) * width + u[keep].astype(np.int64)
    depth = z[keep]
    order = np.lexsort((depth, index))  # by pixel, nearest first
    index, depth = index[order], depth[order]
    first = np.ones(index.size, dtype=bool)
    first[1:] = index[1:] != index[:-1]
    out = np.zeros(height * width, dtype=np.float32)
    out[index[first]] = depth[first]
    return out.reshape(height, width)


def beam_pixels(focal: float, cx: float, cy: float, size: tuple[int, int]) -> np.ndarray:
    """Sub-pixel (u, v) (M,2) where the 64 lasers cross the image, one azimuth per column:
    v = cy - f·tan(e)/cos(phi), u = cx + f·tan(phi)."""
    height, width = size
    elevation = np.deg2rad(np.linspace(*LIDAR_ELEVATION_DEG, LIDAR_LINES))  # (L,)
    phi = np.linspace(np.arctan(-cx / focal), np.arctan((width - 1 - cx) / focal), width)
    u = np.broadcast_to(cx + focal * np.tan(phi), (LIDAR_LINES, width))
    v = cy - focal * np.tan(elevation)[:, None] / np.cos(phi)[None, :]
    pixels = np.stack([u.ravel(), v.ravel()], axis=1)
    rows, cols = np.rint(pixels[:, 1]), np.rint(pixels[:, 0])
    return pixels[(rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)]


def simulated_scan(depth: np.ndarray, focal: float, cx: float, cy: float) -> np.ndarray:
    """A Velodyne scan (N,4) float32 of a rendered z-depth map (H,W; inf or 0 = sky).

    Each laser return is the rendered depth of the pixel its beam crosses (:func:`beam_pixels`,
    up to ``LIDAR_RANGE``), put on the camera ray through the sub-pixel crossing, then written in
    the synthetic Velodyne's frame. The scan also holds what a real one does: for every return
    its mirror behind the camera, and for every third a farther return on the same ray (seen
    through a gap), placed first in the file, so a reader must drop the first and keep the
    nearest of the second.
    """
    pixels = beam_pixels(focal, cx, cy, depth.shape)
    u, v = pixels[:, 0], pixels[:, 1]
    z = depth[np.rint(v).astype(np.int64), np.rint(u).astype(np.int64)].astype(np.float64)
    ok = np.isfinite(z) & (z > 0) & (z <= LIDAR_RANGE)
    u, v, z = u[ok], v[ok], z[ok]
    camera = np.stack([(u - cx) / focal * z, (v - cy) / focal * z, z], axis=1)  # rectified
    through = camera[::3] * 1.3
    rect = np.concatenate([through, camera, -camera])
    # x_rect = R_rect · (R · x_velo + T)  =>  x_velo = R^T · (R_rect^T · x_rect - T)
    velo = (rect @ SYNTH_RECT - SYNTH_VELO_TRANSLATION) @ SYNTH_VELO_ROTATION
    reflectance = np.full((velo.shape[0], 1), 0.3)
    return np.hstack([velo, reflectance]).astype("<f4")
