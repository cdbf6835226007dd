"""Training augmentation on batches of sample arrays (numpy), deterministic in (seed, epoch, index).

Every random choice of item ``index`` in ``epoch`` comes from ``PCG64([seed, epoch, index])``,
so DataLoader workers agree, a batch gives the same values as its items one by one, and a
resumed run is bit-identical. Modes (:class:`inputs.Augment`):

- ``none``: nothing.
- ``random``: horizontal and vertical flips, each with p = 0.5 (two draws ``random(2)``).
- ``expand``: item ``index`` of ``4 * count`` is sample ``index % count`` flipped as
  ``FLIPS[index // count]`` (as is, horizontal, vertical, both): the paper's fourfold set.
- ``photometric``: a horizontal flip with p = 0.5, then jitter of the gray channel (channel 0)
  only; the class ids and every target and truth map are left as they are (flipped, no more):
  gamma x**g, brightness x*b, contrast (x - mean)*c + mean, clip to [0,1]; with p = BLUR_P a
  Gaussian blur; with p = NOISE_P additive Gaussian noise; clip to [0,1].

Flips apply to every map of the sample together (input, target, target_valid, depth, valid).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from .inputs import Augment

FLIPS = ((False, False), (True, False), (False, True), (True, True))
GAMMA = (0.8, 1.25)  # x ** g, g log-uniform
BRIGHTNESS = (0.8, 1.2)  # x * b
CONTRAST = (0.8, 1.2)  # (x - mean) * c + mean
BLUR_P, BLUR_SIGMA = 0.3, (0.3, 1.2)  # pixels at the model's size
NOISE_P, NOISE_SIGMA = 0.5, (0.0, 0.03)  # in units of the [0,1] input


def expanded(mode: Augment | str) -> int:
    """How many items each sample gives: 4 for ``expand``, else 1."""
    return 4 if Augment(mode) == Augment.EXPAND else 1


def _rng(seed: int, epoch: int, index: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64([seed, epoch, index]))


def flips(mode: Augment | str, seed: int, epoch: int, index: int, count: int) -> tuple[bool, bool]:
    """(horizontal, vertical) flips of item ``index`` of a set of ``count`` samples."""
    mode = Augment(mode)
    if mode == Augment.EXPAND:
        return FLIPS[index // count]
    if mode == Augment.RANDOM:
        h, v = _rng(seed, epoch, index).random(2) < 0.5
        return bool(h), bool(v)
    if mode == Augment.PHOTOMETRIC:
        return bool(_rng(seed, epoch, index).random() < 0.5), False
    return False, False


def _flip(batch: dict[str, np.ndarray], mask: np.ndarray, axis: int) -> None:
    """Flip the samples of ``batch`` selected by ``mask`` (B,) along ``axis`` (-1 or -2)."""
    if not mask.any():
        return
    for array in batch.values():
        array[mask] = np.flip(array[mask], axis=axis)


def _params(seed: int, epoch: int, index: int, shape: tuple[int, int]) -> tuple[Any, ...]:
    """(gamma, brightness, contrast, blur sigma or 0, noise (H,W) or None) of one item."""
    rng = _rng(seed, epoch, index)
    rng.random()  # the flip draw (see flips)
    log_gamma = rng.uniform(np.log(GAMMA[0]), np.log(GAMMA[1]))
    bright, contrast = rng.uniform(BRIGHTNESS[0], BRIGHTNESS[1]), rng.uniform(*CONTRAST)
    blur, noise = rng.random(2) < (BLUR_P, NOISE_P)
    sigma_blur, sigma_noise = rng.uniform(*BLUR_SIGMA), rng.uniform(*NOISE_SIGMA)
    field = None
    if noise:
        field = rng.standard_normal(shape, dtype=np.float32) * np.float32(sigma_noise)
    return float(np.exp(log_gamma)), bright, contrast, sigma_blur if blur else 0.0, field


def _jitter(gray: np.ndarray, indices: Sequence[int], seed: int, epoch: int) -> None:
    """Photometric jitter of the gray channel (B,H,W) float32, in place (module docstring)."""
    params = [_params(seed, epoch, int(i), gray.shape[1:]) for i in indices]
    gamma, bright, contrast = (
        np.array([p[k] for p in params], np.float32).reshape(-1, 1, 1) for k in range(3)
    )
    np.power(gray, gamma, out=gray)
    gray *= bright
    # each item's own mean (a batch's means equal its items' one by one), then one batch op
    means = np.array([gray[b].mean(dtype=np.float64) for b in range(len(params))], np.float32)
    means = means.reshape(-1, 1, 1)
    gray -= means
    gray *= contrast
    gray += means
    np.clip(gray, 0.0, 1.0, out=gray)
    for b, (_, _, _, sigma_blur, noise) in enumerate(params):
        if sigma_blur > 0:
            gray[b] = cv2.GaussianBlur(gray[b], (0, 0), sigma_blur, borderType=cv2.BORDER_REFLECT)
        if noise is not None:
            gray[b] += noise
    np.clip(gray, 0.0, 1.0, out=gray)


def augment_batch(
    batch: dict[str, np.ndarray],
    indices: Sequence[int],
    mode: Augment | str,
    seed: int,
    epoch: int,
    count: int,
) -> np.ndarray:
    """Augment ``batch`` in place (arrays (B,C,H,W) / (B,1,H,W) of items ``indices``).

    ``count`` is the number of samples (``expand`` items run over ``4 * count``). Returns the
    flips applied, (B,2) bool: horizontal, vertical.
    """
    mode = Augment(mode)
    applied = np.array([flips(mode, seed, epoch, int(i), count) for i in indices], dtype=bool)
    applied = applied.reshape(len(indices), 2)
    _flip(batch, applied[:, 0], -1)
    _flip(batch, applied[:, 1], -2)
    if mode == Augment.PHOTOMETRIC and len(indices):
        gray = np.ascontiguousarray(batch["input"][:, 0])  # (B,H,W)
        _jitter(gray, indices, seed, epoch)
        batch["input"][:, 0] = gray
    return applied
