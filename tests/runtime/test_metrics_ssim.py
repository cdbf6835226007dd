"""SSIM and UQI: torchmetrics on dense maps, a brute-force numpy reference on sparse ones."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from skimage import data as skdata
from torchmetrics.functional.image import (
    structural_similarity_index_measure as tm_ssim,
)
from torchmetrics.functional.image import (
    universal_image_quality_index as tm_uqi,
)

from spdnn_compiler.runtime.infer.metrics import image_metrics, ssim, ssim_uqi, uqi


def _photo(name: str) -> np.ndarray:
    """A scikit-image sample photo (every 2nd pixel, cropped) as a gray map in [0, 1]."""
    img = getattr(skdata, name)()
    if img.ndim == 3:
        img = img[..., :3].mean(axis=2)
    img = img[::2, ::2][:120, :176].astype(np.float64)  # small enough for a fast reference
    return (img - img.min()) / (img.max() - img.min())


def _pairs() -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    """(prediction, truth) batches in [0, 1]: random, smooth depth-like and photos."""
    gen = torch.Generator().manual_seed(0)
    rand = torch.rand(3, 1, 40, 57, generator=gen, dtype=torch.float64)
    out = {"random": (rand, torch.rand(3, 1, 40, 57, generator=gen, dtype=torch.float64))}
    rows = torch.linspace(0.05, 1.0, 80, dtype=torch.float64)[:, None].expand(80, 264)
    cols = torch.linspace(0, 6, 264, dtype=torch.float64)[None, :]
    road = (rows * (1 + 0.1 * torch.sin(cols))).clamp(0, 1)[None, None]
    noise = 0.02 * torch.randn(1, 1, 80, 264, generator=gen, dtype=torch.float64)
    out["road"] = ((road + noise).clamp(0, 1), road)
    for name in ("camera", "coins", "moon", "astronaut"):
        gt = torch.from_numpy(_photo(name))[None, None]
        pred = torch.nn.functional.avg_pool2d(gt, 5, 1, 2, count_include_pad=False)
        out[name] = (pred, gt)
    return out


PAIRS = _pairs()


@pytest.mark.parametrize("name", sorted(PAIRS))
def test_dense_ssim_equals_torchmetrics(name: str) -> None:
    pred, gt = PAIRS[name]
    ours = torch.tensor(ssim(pred, gt), dtype=torch.float64)
    ref = tm_ssim(pred, gt, data_range=1.0, reduction="none")
    assert torch.allclose(ours, ref, atol=1e-8, rtol=0)
    ref32 = tm_ssim(pred.float(), gt.float(), data_range=1.0, reduction="none")
    assert torch.allclose(ours, ref32.double(), atol=1e-4, rtol=0)
    assert ours.min() < 0.999  # the pairs differ, so the comparison can fail


@pytest.mark.parametrize("name", sorted(PAIRS))
def test_dense_uqi_equals_torchmetrics(name: str) -> None:
    pred, gt = PAIRS[name]
    ours = uqi(pred, gt)
    for i in range(pred.shape[0]):
        ref = float(tm_uqi(pred[i : i + 1], gt[i : i + 1]))
        assert ours[i] == pytest.approx(ref, abs=1e-4)


def test_image_metrics_ssim_uqi_use_normalised_depth() -> None:
    pred, gt = PAIRS["camera"]
    depth_gt, depth_pred = 0.5 + 79.5 * gt[0, 0], 0.5 + 79.5 * pred[0, 0]
    row = image_metrics(depth_pred.numpy(), depth_gt.numpy())
    p, g = (depth_pred / 80).clamp(0, 1)[None, None], (depth_gt / 80).clamp(0, 1)[None, None]
    assert row["ssim"] == pytest.approx(float(tm_ssim(p, g, data_range=1.0)), abs=1e-4)
    assert row["uqi"] == pytest.approx(float(tm_uqi(p, g)), abs=1e-4)


def _np_reference(x: np.ndarray, y: np.ndarray, m: np.ndarray, index: str) -> float | None:
    """SSIM/UQI by brute force: weighted two-pass statistics of each valid pixel's window."""
    d = np.arange(11) - 5.0
    g = np.exp(-(d**2) / (2 * 1.5**2))
    kernel = np.outer(g, g) / g.sum() ** 2
    xp, yp, mp = (np.pad(a, 5, mode="reflect") for a in (x, y, m.astype(np.float64)))
    values: list[float] = []
    h, w = x.shape
    for i in range(h):
        for j in range(w):
            if not m[i, j] or (index == "uqi" and not (5 <= i < h - 5 and 5 <= j < w - 5)):
                continue
            wk = kernel * mp[i : i + 11, j : j + 11]
            wk = wk / wk.sum()
            xw, yw = xp[i : i + 11, j : j + 11], yp[i : i + 11, j : j + 11]
            mx, my = (wk * xw).sum(), (wk * yw).sum()
            vx, vy = (wk * (xw - mx) ** 2).sum(), (wk * (yw - my) ** 2).sum()
            cxy = (wk * (xw - mx) * (yw - my)).sum()
            if index == "ssim":
                c1, c2 = 0.01**2, 0.03**2
                v = (2 * mx * my + c1) * (2 * cxy + c2) / ((mx**2 + my**2 + c1) * (vx + vy + c2))
            else:
                v = 4 * mx * my * cxy / ((mx**2 + my**2) * (vx + vy) + np.finfo(np.float64).eps)
            values.append(v)
    return float(np.mean(values)) if values else None


@pytest.mark.parametrize("density", [1.0, 0.5, 0.08])
def test_sparse_ssim_uqi_match_brute_force(density: float) -> None:
    rng = np.random.default_rng(int(density * 100))
    y = rng.uniform(0.1, 0.9, (18, 23))
    x = np.clip(y + rng.normal(0, 0.1, y.shape), 0, 1)
    m = rng.random(y.shape) < density
    m[9, 11] = True
    ours_s = ssim(x, y, m)[0]
    ours_u = uqi(x, y, m)[0]
    assert ours_s == pytest.approx(_np_reference(x, y, m, "ssim"), abs=1e-10)
    assert ours_u == pytest.approx(_np_reference(x, y, m, "uqi"), abs=1e-10)
    if density == 1.0:
        t = (torch.from_numpy(x)[None, None], torch.from_numpy(y)[None, None])
        assert ours_s == pytest.approx(float(tm_ssim(*t, data_range=1.0)), abs=1e-10)
        assert ours_u == pytest.approx(float(tm_uqi(*t)), abs=1e-10)


def test_ssim_uqi_ignore_any_value_at_invalid_pixels() -> None:
    pred, gt = PAIRS["road"]
    mask = torch.rand(gt.shape, generator=torch.Generator().manual_seed(1)) < 0.3
    junk = torch.where(mask, pred, torch.nan), torch.where(mask, gt, -7.0)
    assert ssim_uqi(*junk, mask) == ssim_uqi(pred, gt, mask)


def test_all_ones_mask_is_the_dense_index() -> None:
    pred, gt = PAIRS["road"]
    ones = torch.ones_like(gt, dtype=torch.bool)
    assert ssim(pred, gt, ones) == pytest.approx(ssim(pred, gt), abs=1e-12)
    assert uqi(pred, gt, ones) == pytest.approx(uqi(pred, gt), abs=1e-12)


def test_sparse_index_is_not_the_zero_filled_dense_index() -> None:
    pred, gt = PAIRS["road"]
    mask = torch.zeros_like(gt, dtype=torch.bool)
    mask[..., ::4, :] = True  # lidar-like scan lines
    sparse = ssim(pred, gt, mask)[0]
    assert sparse is not None and sparse > 0.5
    assert abs(sparse - ssim(pred * mask, gt * mask)[0]) > 0.01  # type: ignore[operator]


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.floats(0.05, 1.0))
def test_invalid_pixels_do_not_matter(seed: int, density: float) -> None:
    rng = np.random.default_rng(seed)
    gt = rng.uniform(1.0, 90.0, (24, 31))
    pred = gt * rng.uniform(0.7, 1.3, gt.shape)
    valid = rng.random(gt.shape) < density
    valid[12, 15] = True
    base = image_metrics(pred, np.where(valid, gt, 0.0))
    other = np.where(valid, pred, rng.uniform(-5, 500, gt.shape))
    other[~valid & (rng.random(gt.shape) < 0.3)] = np.nan
    assert image_metrics(other, np.where(valid, gt, 0.0)) == base
    assert image_metrics(other, np.where(valid, gt, 7.0), valid) == base


def test_ssim_is_symmetric_and_one_for_identical_maps() -> None:
    pred, gt = PAIRS["coins"]
    assert ssim(pred, gt) == pytest.approx(ssim(gt, pred), abs=1e-12)
    assert ssim(gt, gt)[0] == pytest.approx(1.0, abs=1e-12)
