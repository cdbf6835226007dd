"""Stereo targets (the paper's "depth map" and "post-processed depth map") with OpenCV.

``raw``: StereoSGBM on the rectified gray pair; pixels where matching fails (uniqueness,
speckle filter, the left band no right pixel can match) are holes, 0 = invalid.
``post``: the right matcher too, a left-right consistency check, the WLS edge-preserving filter
of ``cv2.ximgproc`` guided by the left image, then hole filling: a dense map.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ...errors import DataError, Location
from .classes import NUM_CLASSES
from .io import read_photo


@dataclass(frozen=True)
class SgbmParams:
    """SGBM settings; ``max_disp`` must be a positive multiple of 16."""

    max_disp: int = 64
    block: int = 5
    uniqueness: int = 10
    speckle_window: int = 100
    speckle_range: int = 2
    wls_lambda: float = 8000.0
    wls_sigma: float = 1.5
    lr_tolerance: float = 1.0


def default_max_disp(width: int) -> int:
    """A disparity range that covers ~2.5 m at KITTI's rig: 64 at 528 px, 160 at 1242 px."""
    return max(16, int(np.ceil(width * 0.12 / 16.0)) * 16)


def _gray(image: np.ndarray) -> np.ndarray:
    """uint8 gray (H,W) of a gray or RGB image."""
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def _matcher(params: SgbmParams) -> cv2.StereoSGBM:
    """The left matcher (gray input, so P1/P2 use one channel)."""
    block = params.block
    return cv2.StereoSGBM.create(
        minDisparity=0,
        numDisparities=params.max_disp,
        blockSize=block,
        P1=8 * block * block,
        P2=32 * block * block,
        disp12MaxDiff=-1,  # no built-in left-right check: that belongs to the post-processing
        uniquenessRatio=params.uniqueness,
        speckleWindowSize=params.speckle_window,
        speckleRange=params.speckle_range,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )


def _check(left: np.ndarray, right: np.ndarray, params: SgbmParams) -> None:
    """Reject pairs SGBM cannot match: different shapes, too narrow for the disparity range."""
    if left.shape[:2] != right.shape[:2]:
        raise ValueError(f"left {left.shape[:2]} and right {right.shape[:2]} sizes differ")
    if params.max_disp <= 0 or params.max_disp % 16:
        raise ValueError(f"max disparity must be a positive multiple of 16, got {params.max_disp}")
    if left.shape[1] <= params.max_disp:
        raise ValueError(f"image width {left.shape[1]} must exceed max disparity {params.max_disp}")


def _compute(
    matcher: cv2.StereoMatcher, first: np.ndarray, second: np.ndarray, pad: int, right: bool = False
) -> np.ndarray:
    """``matcher.compute`` on images padded by ``pad`` columns, cropped back: int16 (H,W).

    SGBM leaves the first ``max_disp`` columns unmatched; padding lets the pixels there whose
    disparity is smaller than their column still find their match (the right matcher's band is
    on the other side); the left-right check then removes the pixels that matched the padding.
    """
    border = (0, pad) if right else (pad, 0)
    a = cv2.copyMakeBorder(first, 0, 0, *border, cv2.BORDER_CONSTANT, value=0)
    b = cv2.copyMakeBorder(second, 0, 0, *border, cv2.BORDER_CONSTANT, value=0)
    out = matcher.compute(a, b)
    return out[:, : first.shape[1]] if right else out[:, pad:]


def raw_disparity(left: np.ndarray, right: np.ndarray, params: SgbmParams) -> np.ndarray:
    """SGBM disparity (H,W) float32 in px; 0 where matching failed.

    Plain OpenCV behaviour (no padding): the left ``max_disp`` columns stay holes, as do the
    pixels the uniqueness and speckle tests reject.
    """
    _check(left, right, params)
    fixed = _matcher(params).compute(_gray(left), _gray(right))  # int16, 1/16 px, -16 = invalid
    disp = fixed.astype(np.float32) / 16.0
    disp[disp <= 0] = 0.0
    return disp


def lr_consistent(disp_left: np.ndarray, disp_right: np.ndarray, tol: float) -> np.ndarray:
    """Mask (H,W): left disparity d at x agrees with the right map at x - d within ``tol`` px."""
    h, w = disp_left.shape
    xr = np.rint(np.arange(w)[None, :] - disp_left).astype(np.int64)
    inside = (xr >= 0) & (disp_left > 0)
    back = np.take_along_axis(disp_right, np.clip(xr, 0, w - 1), 1)
    return inside & (back > 0) & (np.abs(back - disp_left) <= tol)


def fill_holes(disp: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Fill invalid pixels row by row with the smaller (background) of the nearest valid values
    to the left and right; rows with no valid pixel take the column-wise nearest valid row."""
    h, w = disp.shape
    idx = np.where(valid, np.arange(w)[None, :], -1)
    left_idx = np.maximum.accumulate(idx, axis=1)  # nearest valid at or left of x, -1 if none
    ridx = np.where(valid, np.arange(w)[None, :], w)
    right_idx = np.minimum.accumulate(ridx[:, ::-1], axis=1)[:, ::-1]  # w if none
    rows = np.arange(h)[:, None]
    left_val = np.where(left_idx >= 0, disp[rows, np.clip(left_idx, 0, w - 1)], np.inf)
    right_val = np.where(right_idx < w, disp[rows, np.clip(right_idx, 0, w - 1)], np.inf)
    fill = np.minimum(left_val, right_val)
    out = np.where(valid, disp, fill)
    empty = ~np.isfinite(out).all(axis=1)
    if empty.any() and not empty.all():  # whole rows without a match: copy the nearest good row
        good = np.flatnonzero(~empty)
        nearest = good[np.abs(good[None, :] - np.flatnonzero(empty)[:, None]).argmin(axis=1)]
        out[empty] = out[nearest]
    out[~np.isfinite(out)] = 0.0
    return out.astype(np.float32)


def post_disparity(left: np.ndarray, right: np.ndarray, params: SgbmParams) -> np.ndarray:
    """Dense disparity (H,W) float32: SGBM left+right, LR check, WLS guided by left, hole fill."""
    _check(left, right, params)
    gl, gr = _gray(left), _gray(right)
    left_matcher = _matcher(params)
    right_matcher = cv2.ximgproc.createRightMatcher(left_matcher)
    fixed_l = _compute(left_matcher, gl, gr, params.max_disp)  # int16, 1/16 px
    # int16, negative disparities of the right view
    fixed_r = _compute(right_matcher, gr, gl, params.max_disp, right=True)
    dl = np.maximum(fixed_l.astype(np.float32) / 16.0, 0.0)
    dr = np.maximum(-fixed_r.astype(np.float32) / 16.0, 0.0)
    consistent = lr_consistent(dl, dr, params.lr_tolerance)
    # Occlusions and mismatches out, then fill them from the background before filtering so the
    # WLS filter never smooths holes (0) into the surfaces around them.
    filled = fill_holes(dl, consistent)
    wls = cv2.ximgproc.createDisparityWLSFilterGeneric(False)
    wls.setLambda(params.wls_lambda)
    wls.setSigmaColor(params.wls_sigma)
    guide = left if left.ndim == 3 else cv2.cvtColor(left, cv2.COLOR_GRAY2RGB)
    fixed = np.rint(filled * 16.0).astype(np.int16)
    smooth = wls.filter(fixed, guide).astype(np.float32) / 16.0
    smooth = np.where(smooth > 0, smooth, 0.0)
    return fill_holes(smooth, smooth > 0)


@dataclass(frozen=True)
class Match:
    """The disparity of one pair, the range used and the share of pixels it covers."""

    disparity: np.ndarray  # (H,W) float32 px, 0 = invalid
    max_disp: int
    covered_pct: float


def match_files(left: Path, right: Path, post: bool = False, max_disp: int | None = None) -> Match:
    """Read a rectified pair and match it (raw SGBM, or post-processed with ``post``).

    DataError naming the file for a pair that is not two photos of the same size: a 16-bit map
    or a label map given as an image, sizes that differ, an image narrower than the range.
    """
    image_l, image_r = _read_view(Path(left)), _read_view(Path(right))
    params = SgbmParams(max_disp=max_disp or default_max_disp(image_l.shape[1]))
    try:
        disp = (post_disparity if post else raw_disparity)(image_l, image_r, params)
    except ValueError as exc:
        raise DataError(
            str(exc),
            Location(str(right)),
            hint="the pair must be rectified images of the same size",
        ) from None
    return Match(disp, params.max_disp, 100.0 * float(np.mean(disp > 0)))


def _read_view(path: Path) -> np.ndarray:
    """One view as uint8 RGB; DataError if it looks like a map rather than a photo."""
    image, mode = read_photo(path)
    if mode in ("L", "P") and int(image.max()) < NUM_CLASSES:
        raise DataError(
            f"{path.name} is an 8-bit single-channel image whose values are all below "
            f"{NUM_CLASSES}, which looks like a label map (class ids), not a photo",
            Location(str(path)),
            hint="pass the 8-bit colour or gray views (KITTI: image_2/ and image_3/)",
        )
    return image
