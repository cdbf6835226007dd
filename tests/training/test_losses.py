"""The depth losses against independent references (numpy/scipy) and their rules."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.ndimage import uniform_filter

from spdnn_compiler.runtime.model.checkpoint import Checkpoint
from spdnn_compiler.runtime.model.config import Loss, Recipe, TrainConfig
from spdnn_compiler.runtime.train.losses import (
    LOG_WEIGHT,
    NEAR,
    REL_WEIGHT,
    SSIM_WEIGHT,
    depth_loss,
    masked_dssim,
    masked_log_ratio,
    masked_mse,
    masked_relative,
)


def _pair(seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    pred = torch.rand(2, 1, 12, 17, generator=g)
    target = torch.rand(2, 1, 12, 17, generator=g)
    valid = torch.rand(2, 1, 12, 17, generator=g) > 0.3
    return pred, target, valid


def test_mse_and_relative_are_means_over_valid_pixels_only() -> None:
    pred, target, valid = _pair()
    p, t, v = pred.numpy(), target.numpy(), valid.numpy()
    assert masked_mse(pred, target, valid).item() == pytest.approx(((p - t) ** 2)[v].mean(), 1e-5)
    rel = np.abs(p - t) / np.maximum(t, NEAR)
    assert masked_relative(pred, target, valid).item() == pytest.approx(rel[v].mean(), 1e-5)


def _ssim_reference(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """SSIM over 3x3 windows with reflection at the border, written with scipy's filters."""
    c1, c2 = 0.01**2, 0.03**2
    f = lambda a: uniform_filter(a, size=3, mode="mirror")  # noqa: E731  (mirror = torch reflect)
    mx, my = f(x), f(y)
    vx, vy, cov = f(x * x) - mx**2, f(y * y) - my**2, f(x * y) - mx * my
    return ((2 * mx * my + c1) * (2 * cov + c2)) / ((mx**2 + my**2 + c1) * (vx + vy + c2))


def test_dssim_matches_a_scipy_reference_and_is_zero_for_equal_maps() -> None:
    pred, target, valid = _pair(1)
    ref = np.stack([
        _ssim_reference(pred[i, 0].double().numpy(), target[i, 0].double().numpy())
        for i in range(2)
    ])[:, None]  # fmt: skip
    expected = np.clip((1 - ref) / 2, 0, 1)[valid.numpy()].mean()
    assert masked_dssim(pred, target, valid).item() == pytest.approx(expected, rel=1e-4)
    assert masked_dssim(target, target, valid).item() == pytest.approx(0.0, abs=1e-6)


def test_the_combined_losses_add_their_weighted_terms() -> None:
    pred, target, valid = _pair(2)
    mse = masked_mse(pred, target, valid)
    rel = masked_relative(pred, target, valid)
    dssim = masked_dssim(pred, target, valid)
    assert depth_loss(Loss.MSE, pred, target, valid).item() == pytest.approx(mse.item())
    assert depth_loss(None, pred, target, valid).item() == pytest.approx(mse.item())
    both = (mse + REL_WEIGHT * rel).item()
    assert depth_loss(Loss.MSE_REL, pred, target, valid).item() == pytest.approx(both, 1e-6)
    full = both + SSIM_WEIGHT * dssim.item()
    assert depth_loss(Loss.MSE_REL_SSIM, pred, target, valid).item() == pytest.approx(full, 1e-6)
    logs = (mse + LOG_WEIGHT * masked_log_ratio(pred, target, valid) + SSIM_WEIGHT * dssim).item()
    assert depth_loss(Loss.MSE_LOG_SSIM, pred, target, valid).item() == pytest.approx(logs, 1e-6)


def test_the_log_ratio_is_a_mean_over_valid_pixels_with_both_sides_floored() -> None:
    pred, target, valid = _pair(3)
    pred[0, 0, 0, 0], target[0, 0, 1, 1] = 0.001, 0.0  # below NEAR: floored, not -inf
    valid[0, 0, 0, 0] = valid[0, 0, 1, 1] = True
    p, t, v = pred.double().numpy(), target.double().numpy(), valid.numpy()
    expected = np.abs(np.log(np.maximum(p, NEAR)) - np.log(np.maximum(t, NEAR)))[v].mean()
    assert masked_log_ratio(pred, target, valid).item() == pytest.approx(expected, rel=1e-5)


def test_the_log_ratio_costs_halving_like_doubling_where_the_relative_error_does_not() -> None:
    target = torch.full((1, 1, 2, 2), 0.2)
    valid = torch.ones_like(target, dtype=torch.bool)
    low, high = (
        masked_log_ratio(target / 2, target, valid),
        masked_log_ratio(target * 2, target, valid),
    )
    assert low.item() == pytest.approx(high.item(), rel=1e-6)
    assert low.item() == pytest.approx(np.log(2), rel=1e-6)
    rel_low, rel_high = (
        masked_relative(target / 2, target, valid),
        masked_relative(target * 2, target, valid),
    )
    assert rel_low.item() == pytest.approx(0.5) and rel_high.item() == pytest.approx(1.0)


def test_the_relative_term_weighs_a_near_error_more_than_the_same_far_error() -> None:
    target = torch.tensor([[[[0.05, 0.75]]]])
    valid = torch.ones_like(target, dtype=torch.bool)
    near = depth_loss(Loss.MSE_REL, target + torch.tensor([[[[0.01, 0.0]]]]), target, valid)
    far = depth_loss(Loss.MSE_REL, target + torch.tensor([[[[0.0, 0.01]]]]), target, valid)
    assert near.item() > 5 * far.item()
    mse_near = depth_loss(Loss.MSE, target + torch.tensor([[[[0.01, 0.0]]]]), target, valid)
    mse_far = depth_loss(Loss.MSE, target + torch.tensor([[[[0.0, 0.01]]]]), target, valid)
    assert mse_near.item() == pytest.approx(mse_far.item(), rel=1e-3)


def test_the_paper_recipe_keeps_mse_and_an_explicit_loss_wins() -> None:
    base = TrainConfig(data="d", out="o", recipe=Recipe.PAPER)
    assert base.resolved().loss is Loss.MSE
    assert base.overridden(loss=Loss.MSE_REL).resolved().loss is Loss.MSE_REL


def test_a_checkpoint_written_before_the_loss_setting_reads_as_mse() -> None:
    new = Checkpoint(config=TrainConfig(data="d", out="o", model=["a.yaml"]),
                     model={"w": torch.zeros(1)}, source_sha256="0" * 64)  # fmt: skip
    payload = new.to_payload()
    assert Checkpoint.from_payload(payload, "new.pt").config.loss is None  # unset: the recipe's
    payload["config"].pop("loss")
    assert Checkpoint.from_payload(payload, "old.pt").config.loss is Loss.MSE
