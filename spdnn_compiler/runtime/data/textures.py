"""Textures from photos scikit-image ships (brick, grass, gravel), with a blur stack per texture.

Each texture is a (LEVELS, 512, 512) float32 stack: level l is the photo blurred for a pixel
footprint of 2**l texels, so distant surfaces are sampled from a blurrier level (no aliasing,
and the texture gradient becomes a depth cue). Values are normalised to mean 1.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
from skimage import data as photos

LEVELS = 6


def _stack(gray: np.ndarray, contrast: float) -> np.ndarray:
    """Blur stack of a uint8 photo, mean 1 and std ``contrast`` at level 0."""
    base = gray.astype(np.float32)
    base = (base - base.mean()) / (base.std() + 1e-6) * contrast + 1.0
    levels = [base]
    for level in range(1, LEVELS):
        sigma = 0.5 * 2.0**level
        levels.append(cv2.GaussianBlur(base, (0, 0), sigma, borderType=cv2.BORDER_REFLECT))
    return np.stack(levels).astype(np.float32)


@lru_cache(maxsize=1)
def textures() -> dict[str, np.ndarray]:
    """name -> blur stack; built once per process from skimage's bundled photos (no download)."""
    brick = photos.brick()
    grass = photos.grass()
    gravel = photos.gravel()
    # Smooth "plaster" / paint: the gravel photo heavily blurred, low contrast.
    plaster = cv2.GaussianBlur(gravel, (0, 0), 6)
    return {
        "brick": _stack(brick, 0.25),
        "grass": _stack(grass, 0.35),
        "gravel": _stack(gravel, 0.22),
        "plaster": _stack(plaster, 0.3),
        "smooth": _stack(plaster, 0.12),
    }


def sample(
    stack: np.ndarray, s: np.ndarray, t: np.ndarray, footprint: np.ndarray, texels_per_m: float
) -> np.ndarray:
    """Texture values at surface coordinates (s, t) metres; ``footprint`` = metres per pixel.

    The photo is mirror-tiled (seamless); the level is log2 of the texels one pixel covers.
    One flat ``np.take`` instead of 3-D fancy indexing: this is the renderer's hot loop.
    """
    levels, size = stack.shape[0], stack.shape[1]
    assert size & (size - 1) == 0, "texture size must be a power of two"
    scale = np.float32(texels_per_m)
    texels = footprint * scale
    level = np.zeros(texels.shape, dtype=np.int32)
    for k in range(1, levels):  # floor(log2(texels)) clipped to [0, levels - 1]
        level += texels >= np.float32(2**k)
    period = 2 * size - 1  # mirror tiling has period 2·size: bit mask instead of modulo
    i = (t * scale).astype(np.int32) & period
    j = (s * scale).astype(np.int32) & period
    i = np.minimum(i, period - i)  # mirror: i in [size, 2size) -> 2size-1-i
    j = np.minimum(j, period - j)
    return np.take(stack.reshape(-1), (level * size + i) * size + j)
