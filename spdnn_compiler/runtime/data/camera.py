"""The calibrated stereo rig (KITTI-like) and disparity <-> depth conversion."""

from __future__ import annotations

from dataclasses import dataclass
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
