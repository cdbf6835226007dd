"""The runtime's one depth colour map: nearness through a matplotlib colour map.

Depth is first made *nearness* in [0, 1] (1 at the near end of the range, 0 at the far end),
then coloured by a matplotlib colour map (``jet`` by default: the paper's red near, blue far;
``magma`` or ``inferno`` give the monodepth2 look, bright near). The range is ``fixed`` (0 to
80 m for every image, so images compare) or ``auto`` (the 5th to 95th percentile of each image's
valid depth, as monodepth2 does, so an indoor scene is not all red). Invalid depth (0, NaN) is
drawn gray.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from ...errors import DataError
from .camera import MAX_DEPTH
from .choices import RANGES

DEFAULT_CMAP = "jet"
INVALID_RGB = (128, 128, 128)
BAR_WIDTH = 48  # pixels of the colour bar beside each colour map


@lru_cache(maxsize=16)
def lut(name: str) -> np.ndarray:
    """A matplotlib colour map as a (256, 3) uint8 RGB table; DataError for an unknown name."""
    import matplotlib  # late: ~0.2 s, paid only when a depth map is coloured

    try:
        cmap = matplotlib.colormaps[name]
    except KeyError:
        raise DataError(
            f"unknown colour map {name!r}",
            hint="use a matplotlib name such as jet, magma, inferno, viridis, turbo",
        ) from None
    table = cmap(np.linspace(0.0, 1.0, 256))[:, :3]
    return np.round(table * 255).astype(np.uint8)


def depth_range(
    depth: np.ndarray, mode: str = "fixed", max_depth: float = MAX_DEPTH
) -> tuple[float, float]:
    """(near, far) in metres: (0, max_depth), or the 5th-95th percentile of valid depth."""
    if mode not in RANGES:
        raise DataError(f"unknown range {mode!r}; choose fixed or auto")
    if mode == "fixed":
        return 0.0, float(max_depth)
    valid = depth[np.isfinite(depth) & (depth > 0)]
    if valid.size == 0:
        return 0.0, float(max_depth)
    near, far = np.percentile(valid, [5, 95])
    if far - near < 1e-3:  # a flat map: a 1 m window around it
        near, far = max(near - 0.5, 0.0), near + 0.5
    return float(near), float(far)


def colour_depth(
    depth: np.ndarray,
    cmap: str = DEFAULT_CMAP,
    value_range: tuple[float, float] = (0.0, MAX_DEPTH),
) -> np.ndarray:
    """Depth in metres (H,W) as RGB (H,W,3) uint8: near end red (jet), gray where invalid."""
    depth = np.asarray(depth, dtype=np.float32)
    near, far = value_range
    valid = np.isfinite(depth) & (depth > 0)
    nearness = 1.0 - np.clip((np.where(valid, depth, far) - near) / max(far - near, 1e-6), 0, 1)
    rgb = lut(cmap)[np.round(nearness * 255).astype(np.uint8)]
    rgb[~valid] = INVALID_RGB
    return rgb


def colour_bar(height: int, cmap: str, value_range: tuple[float, float]) -> np.ndarray:
    """A (height, BAR_WIDTH, 3) RGB bar: near at the top, labelled in metres."""
    near, far = value_range
    ramp = np.linspace(1.0, 0.0, max(height, 1))[:, None].repeat(BAR_WIDTH // 2, axis=1)
    bar = np.full((height, BAR_WIDTH, 3), 255, np.uint8)
    bar[:, : BAR_WIDTH // 2] = lut(cmap)[np.round(ramp * 255).astype(np.uint8)]
    for frac in (0.0, 0.5, 1.0):
        y = int(np.clip(frac * (height - 1), 8, max(height - 2, 8)))
        label = f"{near + frac * (far - near):.3g}"
        cv2.putText(bar, label, (BAR_WIDTH // 2 + 1, y), cv2.FONT_HERSHEY_PLAIN, 0.7, (0, 0, 0), 1)
    return bar


def colour_map(
    depth: np.ndarray,
    max_depth: float = MAX_DEPTH,
    cmap: str = DEFAULT_CMAP,
    mode: str = "fixed",
    bar: bool = True,
) -> np.ndarray:
    """The coloured depth (RGB) with a labelled colour bar on its right (``bar``)."""
    value_range = depth_range(depth, mode, max_depth)
    rgb = colour_depth(depth, cmap, value_range)
    if not bar:
        return rgb
    return np.concatenate([rgb, colour_bar(depth.shape[0], cmap, value_range)], axis=1)


def colour_disparity(
    disparity: np.ndarray, max_disp: float, cmap: str = DEFAULT_CMAP
) -> np.ndarray:
    """A disparity map (H,W) in pixels as RGB with its bar: large disparity (near) red with jet,
    on the fixed scale 0 to ``max_disp``; gray where the disparity is 0 (invalid)."""
    disparity = np.asarray(disparity, dtype=np.float32)
    valid = np.isfinite(disparity) & (disparity > 0)
    nearness = np.clip(np.where(valid, disparity, 0.0) / max(float(max_disp), 1e-6), 0, 1)
    rgb = lut(cmap)[np.round(nearness * 255).astype(np.uint8)]
    rgb[~valid] = INVALID_RGB
    bar = colour_bar(disparity.shape[0], cmap, (float(max_disp), 0.0))  # labels: px, top = near
    return np.concatenate([rgb, bar], axis=1)
