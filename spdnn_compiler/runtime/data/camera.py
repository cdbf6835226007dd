"""The calibrated stereo rig (KITTI-like) and disparity <-> depth conversion."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

# KITTI stereo 2015, camera 2 (P_rect_02) at 1242x375: f = 721.5377 px, cx = 609.5593, cy = 172.854.
KITTI_WIDTH = 1242
KITTI_HEIGHT = 375
KITTI_FOCAL = 721.5377
KITTI_CX = 609.5593
KITTI_CY = 172.854
KITTI_BASELINE = 0.54  # metres between the two colour cameras
KITTI_CAMERA_HEIGHT = 1.65  # metres above the road
MAX_DEPTH = 80.0  # metres: the normalisation range (docs/data.md)

# Bounds of the per-sample rig of ``spdnnc data synth`` (docs/data.md, "Randomisation"): the
# camera height above the road (m), the pitch (degrees, + = looking down) and the focal length
# as a factor of the scaled KITTI focal. Each sample's values are in its calibration file.
CAMERA_HEIGHT_RANGE = (1.4, 1.9)
PITCH_DEG_RANGE = (-2.5, 2.5)
FOCAL_SCALE_RANGE = (0.87, 1.13)


@dataclass(frozen=True)
class Rig:
    """A rectified stereo pair: square pixels, right camera ``baseline`` metres to the right."""

    height: int
    width: int
    focal: float
    cx: float
    cy: float
    baseline: float = KITTI_BASELINE
    camera_height: float = KITTI_CAMERA_HEIGHT
    pitch: float = 0.0  # radians about the x axis (the baseline), + = looking down

    @classmethod
    def kitti(cls, height: int = 160, width: int = 528) -> Rig:
        """KITTI's rig scaled to ``height x width`` (focal scales with the width)."""
        scale = width / KITTI_WIDTH
        return cls(
            height=height,
            width=width,
            focal=KITTI_FOCAL * scale,
            cx=KITTI_CX * scale,
            cy=KITTI_CY * height / KITTI_HEIGHT,
        )

    def jittered(self, rng: np.random.Generator) -> Rig:
        """This rig with a random camera height, pitch and focal inside the documented bounds
        (``CAMERA_HEIGHT_RANGE``, ``PITCH_DEG_RANGE``, ``FOCAL_SCALE_RANGE``)."""
        height = float(rng.uniform(*CAMERA_HEIGHT_RANGE))
        pitch = float(np.deg2rad(rng.uniform(*PITCH_DEG_RANGE)))
        focal = self.focal * float(rng.uniform(*FOCAL_SCALE_RANGE))
        return replace(self, focal=focal, camera_height=height, pitch=pitch)

    def ray_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """World (y, z) components (H,) float64 of the ray through each image row.

        The camera-frame ray (a, b, 1) with b = (v - cy)/f is pitched into the world frame
        (y down, z forward along the road): y = b·cos p + sin p, z = cos p - b·sin p. Its
        parameter stays the camera z-depth. With no pitch these are exactly (b, 1).
        """
        b = (np.arange(self.height) - self.cy) / self.focal
        if self.pitch == 0.0:
            return b, np.ones_like(b)
        c, s = np.cos(self.pitch), np.sin(self.pitch)
        return b * c + s, c - b * s

    @property
    def focal_baseline(self) -> float:
        """f·B in pixel·metres: disparity = f·B / depth."""
        return self.focal * self.baseline


def disparity_to_depth(disp: np.ndarray, focal: float, baseline: float) -> np.ndarray:
    """Depth (m) = f·B / d for d > 0; 0 (invalid) where d <= 0. Same shape, float32."""
    disp = np.asarray(disp, dtype=np.float32)
    out = np.zeros_like(disp)
    ok = disp > 0
    out[ok] = np.float32(focal * baseline) / disp[ok]
    return out


def depth_to_disparity(depth: np.ndarray, focal: float, baseline: float) -> np.ndarray:
    """Disparity (px) = f·B / z for z > 0; 0 (invalid) where z <= 0 or not finite."""
    depth = np.asarray(depth, dtype=np.float32)
    out = np.zeros_like(depth)
    ok = np.isfinite(depth) & (depth > 0)
    out[ok] = np.float32(focal * baseline) / depth[ok]
    return out


def normalise_depth(depth: Any, max_depth: float = MAX_DEPTH) -> Any:
    """The training target: clip(depth / 80 m, 0, 1) (docs/data.md); invalid (0) stays 0.

    Works on numpy arrays and torch tensors alike (autograd included): both have ``clip``.
    """
    if isinstance(depth, np.ndarray | list | tuple | float | int):
        return np.clip(np.asarray(depth, dtype=np.float32) / np.float32(max_depth), 0.0, 1.0)
    return (depth / max_depth).clip(0.0, 1.0)


def denormalise_depth(target: Any, max_depth: float = MAX_DEPTH) -> Any:
    """Inverse of :func:`normalise_depth`: exact for depths in [0, 80] m (beyond clips to 80)."""
    if isinstance(target, np.ndarray | list | tuple | float | int):
        return np.asarray(target, dtype=np.float32) * np.float32(max_depth)
    return target * max_depth
