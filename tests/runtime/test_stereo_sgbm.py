"""SGBM raw/post targets on pairs with a known disparity; hole filling; LIDAR-like sampling."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from spdnn_compiler.runtime.data import stereo, targets


def _textured(h: int, w: int, seed: int = 0) -> np.ndarray:
    """Random blobs: a well-textured uint8 image."""
    noise = np.random.default_rng(seed).random((h, w)).astype(np.float32)
    blurred = cv2.GaussianBlur(noise, (0, 0), 1.2)
    return cv2.normalize(blurred, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def _plane_pair(shift: int, h: int = 80, w: int = 240) -> tuple[np.ndarray, np.ndarray]:
    """A fronto-parallel plane: right(x - shift) = left(x), i.e. disparity = shift everywhere."""
    wide = _textured(h, w + shift)
    return wide[:, :w], wide[:, shift : shift + w]


def test_raw_sgbm_recovers_a_known_shift() -> None:
    left, right = _plane_pair(9)
    disp = stereo.raw_disparity(left, right, stereo.SgbmParams(max_disp=32))
    covered = disp > 0
    assert covered.mean() > 0.8
    assert np.median(np.abs(disp[covered] - 9)) < 0.25
    assert (np.abs(disp[covered] - 9) > 2).mean() < 0.02


def test_post_is_dense_and_accurate() -> None:
    left, right = _plane_pair(12)
    rgb = cv2.cvtColor(left, cv2.COLOR_GRAY2RGB)
    disp = stereo.post_disparity(
        rgb, cv2.cvtColor(right, cv2.COLOR_GRAY2RGB), stereo.SgbmParams(max_disp=32)
    )
    assert (disp > 0).all()
    assert (np.abs(disp - 12) > 2).mean() < 0.02


def test_two_planes_step_edge() -> None:
    """Near plane (d = 20) on the right half over a far plane (d = 6): both depths found."""
    h, w = 80, 240
    far, near = _textured(h, w + 40, 1), _textured(h, w + 40, 2)
    x = np.arange(w)
    left = np.where(x[None, :] < w // 2, far[:, x], near[:, x])
    # Right view: far plane at right(x) = F(x + 6); the near plane (left columns w/2..w) moved
    # 20 px left, right(x) = N(x + 20) for x in [w/2 - 20, w - 20), occluding the far one.
    in_near = (x >= w // 2 - 20) & (x < w - 20)
    right = np.where(in_near[None, :], near[:, x + 20], far[:, x + 6])
    disp = stereo.post_disparity(left, right, stereo.SgbmParams(max_disp=32))
    assert np.median(disp[:, 40 : w // 2 - 30]) == pytest.approx(6, abs=0.5)
    assert np.median(disp[:, w // 2 + 10 :]) == pytest.approx(20, abs=0.5)


def test_bad_pairs_are_rejected() -> None:
    a = _textured(40, 100)
    with pytest.raises(ValueError, match="sizes differ"):
        stereo.raw_disparity(a, a[:, :90], stereo.SgbmParams(max_disp=16))
    with pytest.raises(ValueError, match="multiple of 16"):
        stereo.raw_disparity(a, a, stereo.SgbmParams(max_disp=20))
    with pytest.raises(ValueError, match="must exceed"):
        stereo.raw_disparity(a, a, stereo.SgbmParams(max_disp=112))


def test_default_max_disp() -> None:
    assert stereo.default_max_disp(528) == 64
    assert stereo.default_max_disp(1242) == 160
    assert stereo.default_max_disp(100) == 16


def test_fill_holes_prefers_the_background() -> None:
    disp = np.array([[5.0, 0, 0, 9.0], [0, 3.0, 0, 0], [0, 0, 0, 0]], dtype=np.float32)
    filled = stereo.fill_holes(disp, disp > 0)
    assert filled[0].tolist() == [5, 5, 5, 9]  # min(5, 9) = the farther surface
    assert filled[1].tolist() == [3, 3, 3, 3]
    assert filled[2].tolist() == [3, 3, 3, 3]  # empty row: the nearest filled row


def test_lr_consistency() -> None:
    dl = np.array([[0, 0, 2, 2, 2]], dtype=np.float32)
    dr = np.array([[2, 2, 2, 0, 0]], dtype=np.float32)
    dr_bad = np.array([[5, 5, 5, 0, 0]], dtype=np.float32)
    assert stereo.lr_consistent(dl, dr, 1.0).tolist() == [[False, False, True, True, True]]
    assert not stereo.lr_consistent(dl, dr_bad, 1.0).any()


def test_lidar_scan_lines_follow_the_laser_geometry() -> None:
    h, w, f, cx, cy = 160, 528, 306.7, 259.1, 73.75
    depth = np.full((h, w), 10.0, dtype=np.float32)
    sparse = targets.lidar_scan(depth, f, cx, cy)
    centre = np.flatnonzero(sparse[:, int(round(cx))] > 0)
    # At the centre column, laser k sits at v = cy - f·tan(e_k): check the top one (+2 deg).
    assert centre[0] == round(cy - f * np.tan(np.deg2rad(2.0)))
    angles = np.linspace(2.0, -24.8, 64)
    rows = np.rint(cy - f * np.tan(np.deg2rad(angles)))
    assert len(centre) == len(np.unique(rows[(rows >= 0) & (rows < h)]))
    assert 0.05 < (sparse > 0).mean() < 0.5  # sparse, as KITTI's projected Velodyne
    assert set(np.unique(sparse).tolist()) == {0.0, 10.0}
    depth[:, :100] = 0.0  # sky: no return
    depth[:, 100:200] = 150.0  # beyond the 120 m range
    cut = targets.lidar_scan(depth, f, cx, cy)
    assert (cut[:, :200] == 0).all()
    # The other columns keep exactly their returns: the sky and range cuts are per pixel.
    np.testing.assert_array_equal(cut[:, 200:], sparse[:, 200:])
