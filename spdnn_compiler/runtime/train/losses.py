"""Depth losses over the target's valid pixels; the recipe's ``loss`` picks one.

All take ``pred``, ``target`` (normalised depth, depth / 80 m) and ``valid`` as (B,1,H,W):

* ``mse`` -- the paper's mean squared error. On normalised depth it weighs a 1 m error at 5 m
  like one at 60 m, so the near field (what Abs Rel and δ<1.25 measure) barely counts.
* ``mse+rel`` -- MSE plus :data:`REL_WEIGHT` × the mean relative error ``|pred - t| / t``
  (Abs Rel itself, with ``t`` clamped at :data:`NEAR`).
* ``mse+rel+ssim`` -- that plus :data:`SSIM_WEIGHT` × ``(1 - SSIM) / 2`` over 3×3 windows
  (monodepth2's form), which rewards the depth map's local structure.
* ``mse+log+ssim`` -- MSE plus :data:`LOG_WEIGHT` × the mean log ratio ``|log pred - log t|``
  (both floored at :data:`NEAR`) plus the SSIM term. The log ratio is symmetric in the ratio,
  as δ<1.25 is, where the relative error caps an underestimate's cost at 1 and so pulls
  predictions low; its weight puts it at about three times the MSE on a trained model, a loss
  leaning harder toward the relative metrics than ``mse+rel+ssim``.

The relative and SSIM weights put each of those terms near the MSE's size on a trained model
(MSE ≈ 0.007, Abs Rel ≈ 0.2, (1 - SSIM) / 2 ≈ 0.1; the log term is about three times it);
docs/training.md has the sweep that chose the default.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from ..model.config import Loss

REL_WEIGHT = 0.03
SSIM_WEIGHT = 0.05
LOG_WEIGHT = 0.1
NEAR = 0.02  # normalised depth (1.6 m): the relative error's denominator floor
_C1, _C2 = 0.01**2, 0.03**2


def masked_mse(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Mean squared error over the target's valid pixels. (B,1,H,W) each."""
    weight = valid.to(pred.dtype)
    return ((pred - target) ** 2 * weight).sum() / weight.sum().clamp(min=1.0)


def masked_relative(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Mean of |pred - target| / target over valid pixels (target floored at NEAR)."""
    weight = valid.to(pred.dtype)
    rel = (pred - target).abs() / target.clamp(min=NEAR)
    return (rel * weight).sum() / weight.sum().clamp(min=1.0)


def masked_log_ratio(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Mean of |log pred - log target| over valid pixels (both floored at NEAR)."""
    weight = valid.to(pred.dtype)
    ratio = (pred.clamp(min=NEAR).log() - target.clamp(min=NEAR).log()).abs()
    return (ratio * weight).sum() / weight.sum().clamp(min=1.0)


def ssim_map(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """SSIM over 3×3 windows (reflection padded), data range 1. (B,1,H,W) -> (B,1,H,W)."""
    x, y = F.pad(x, (1, 1, 1, 1), mode="reflect"), F.pad(y, (1, 1, 1, 1), mode="reflect")
    mu_x, mu_y = F.avg_pool2d(x, 3, 1), F.avg_pool2d(y, 3, 1)
    var_x = F.avg_pool2d(x * x, 3, 1) - mu_x**2
    var_y = F.avg_pool2d(y * y, 3, 1) - mu_y**2
    cov = F.avg_pool2d(x * y, 3, 1) - mu_x * mu_y
    num = (2 * mu_x * mu_y + _C1) * (2 * cov + _C2)
    den = (mu_x**2 + mu_y**2 + _C1) * (var_x + var_y + _C2)
    return num / den


def masked_dssim(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Mean of (1 - SSIM) / 2 over valid pixels, clamped to [0, 1] per pixel."""
    weight = valid.to(pred.dtype)
    dssim = ((1 - ssim_map(pred, target)) / 2).clamp(0, 1)
    return (dssim * weight).sum() / weight.sum().clamp(min=1.0)


def depth_loss(
    kind: Loss | None, pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor
) -> torch.Tensor:
    """The recipe's loss of a depth prediction (a scalar, differentiable in ``pred``); an unset
    ``kind`` (settings not yet resolved) is the MSE."""
    loss = masked_mse(pred, target, valid)
    if kind in (Loss.MSE_REL, Loss.MSE_REL_SSIM):
        loss = loss + REL_WEIGHT * masked_relative(pred, target, valid)
    if kind is Loss.MSE_LOG_SSIM:
        loss = loss + LOG_WEIGHT * masked_log_ratio(pred, target, valid)
    if kind in (Loss.MSE_REL_SSIM, Loss.MSE_LOG_SSIM):
        loss = loss + SSIM_WEIGHT * masked_dssim(pred, target, valid)
    return loss
