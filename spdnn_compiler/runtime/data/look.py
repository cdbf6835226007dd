"""What a synthetic sample looks like, apart from its geometry: sky, light, haze, ground
albedo (:class:`Look`) and the camera's processing (:class:`Photo`), drawn per sample.

None of it may predict depth: a model trained on the images must read geometry, not brightness
(docs/data.md, "Randomisation"). So the sky is sometimes darker than the ground, the haze that
far surfaces fade into takes the sky's colour (dark at dusk: far is then *darker*), the road is
as often light as dark, and every image gets its own exposure, gamma, white balance, noise and
blur. ``Look()`` and ``Photo()`` with no arguments are the fixed look of version 1 (tests build
scenes by hand with them).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

SKIES = ("clear", "overcast", "dusk")
SKY_P = (0.45, 0.3, 0.25)
# Haze brightness / that of a mid-grey surface. Dusk is darker: its low sun lights the walls
# that face it (often far) more than the road (near), which already makes far brighter.
HAZE_GAIN = {"clear": (0.55, 1.75), "overcast": (0.5, 1.6), "dusk": (0.3, 1.2)}
# The wide skies of synth version 4 (``random_look(wide=True)``): two more kinds, a dark
# (storm, late dusk) and a bright (hazy, white) one, and the horizon's brightness over mid grey
# drawn log-uniformly from a range per kind (version 2: 0.65-2.2 for every kind), so the sky
# is anything from far darker than the road to blown out.
WIDE_SKIES = ("clear", "overcast", "dusk", "dark", "bright")
WIDE_SKY_P = (0.3, 0.2, 0.15, 0.15, 0.2)
WIDE_HORIZON_GAIN = {
    "clear": (0.5, 4.0),
    "overcast": (0.5, 4.0),
    "dusk": (0.3, 2.5),
    "dark": (0.15, 0.7),
    "bright": (2.5, 8.0),
}
WIDE_HAZE_GAIN = {**HAZE_GAIN, "dark": (0.3, 1.2), "bright": (0.8, 2.0)}

Colour = tuple[float, float, float]
_LUMA = np.array([0.299, 0.587, 0.114])  # the weights cv2's RGB -> gray uses


@dataclass(frozen=True)
class Look:
    """Sky, light and ground of one sample (colours linear RGB, ``sun`` on the scene)."""

    sky: str = "clear"
    horizon: Colour = (0.85, 0.88, 0.92)  # sky colour at the horizon
    zenith: Colour = (0.4, 0.55, 0.85)  # sky colour at the top of the image
    clouds: float = 0.15  # how much the cloud texture modulates the sky
    ambient: Colour = (0.45, 0.45, 0.45)  # light that reaches every surface
    direct: Colour = (0.65, 0.65, 0.65)  # sunlight on a surface facing the sun
    haze: Colour = (0.85, 0.85, 0.85)  # colour far surfaces fade into
    haze_distance: float = 250.0  # m: a surface keeps exp(-z / haze_distance) of its colour
    road: float = 0.32  # asphalt albedo
    pavement: Colour = (0.55, 0.53, 0.51)
    verge: Colour = (0.3, 0.45, 0.18)  # grass beside the pavements
    marking: float = 0.85  # lane and edge lines
    window: float = 1.0  # gain of the window glass (reflections)
    road_contrast: float = 1.0  # texture contrast of the ground
    shadows: bool = False  # cast shadows of boxes (raycast.py)


@dataclass(frozen=True)
class Photo:
    """The camera's processing, the same for both views of a pair (noise aside)."""

    exposure: float = 1.0  # gain on the rendered radiance
    gamma: float = 1.0  # output = radiance ** gamma (after exposure, white balance, noise)
    white: Colour = (1.0, 1.0, 1.0)  # per-channel gains
    noise: float = 1.5 / 255.0  # read noise sigma, in [0,1] units
    shot: float = 0.0  # signal-dependent noise: variance += shot * green value
    blur: float = 0.0  # Gaussian sigma (px) of the optics; 0 = sharp


def _unit(rng: np.random.Generator, lo: float, hi: float) -> float:
    """A float drawn uniformly from [lo, hi)."""
    return float(rng.uniform(lo, hi))


def _scaled(colour: Colour | np.ndarray, gain: float) -> Colour:
    """``colour`` times ``gain``, clipped to [0, 1]."""
    c = np.clip(np.asarray(colour, dtype=np.float64) * gain, 0.0, 1.0)
    return (float(c[0]), float(c[1]), float(c[2]))


def luma(colour: Colour | np.ndarray) -> float:
    """Luminance of a linear RGB colour (the gray conversion's weights)."""
    return float(np.asarray(colour, dtype=np.float64) @ _LUMA)


def sun_vector(elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    """Unit vector towards the sun (3,): y is down, azimuth 0 is straight ahead (+z)."""
    el, az = np.deg2rad(elevation_deg), np.deg2rad(azimuth_deg)
    return np.array([np.cos(el) * np.sin(az), -np.sin(el), np.cos(el) * np.cos(az)])


def _sky_light(
    rng: np.random.Generator, sky: str
) -> tuple[float, Colour, Colour, Colour, Colour, float]:
    """Sun elevation (deg), horizon hue, zenith, ambient and direct light, clouds of ``sky``."""
    if sky == "clear":
        elevation = _unit(rng, 12, 70)
        horizon = (0.8, 0.86, 0.95)  # hues: the brightness is set below
        zenith = _scaled((0.3, 0.48, 0.9), _unit(rng, 0.4, 1.1))
        ambient = _scaled((0.9, 0.95, 1.05), _unit(rng, 0.2, 0.5))
        direct = _scaled((1.0, 0.97, 0.9), _unit(rng, 0.45, 0.95))
        clouds = _unit(rng, 0.0, 0.3)
    elif sky == "overcast":
        elevation = _unit(rng, 20, 70)
        horizon = (0.9, 0.9, 0.92)
        zenith = _scaled(horizon, _unit(rng, 0.25, 1.0))
        ambient = _scaled((1.0, 1.0, 1.0), _unit(rng, 0.5, 0.95))
        direct = _scaled((1.0, 1.0, 1.0), _unit(rng, 0.0, 0.12))
        clouds = _unit(rng, 0.2, 0.6)
    elif sky == "dusk":  # a low orange sun, a dark sky
        elevation = _unit(rng, 2, 12)
        horizon = (0.95, 0.55, 0.3)
        zenith = _scaled((0.12, 0.14, 0.32), _unit(rng, 0.4, 1.3))
        ambient = _scaled((0.7, 0.75, 1.0), _unit(rng, 0.12, 0.35))
        direct = _scaled((1.0, 0.62, 0.35), _unit(rng, 0.3, 0.8))
        clouds = _unit(rng, 0.0, 0.4)
    elif sky == "dark":  # storm clouds or late dusk: little light, a slate sky
        elevation = _unit(rng, 5, 40)
        horizon = (0.55, 0.58, 0.65)
        zenith = _scaled((0.2, 0.22, 0.28), _unit(rng, 0.3, 1.0))
        ambient = _scaled((0.8, 0.85, 1.0), _unit(rng, 0.1, 0.35))
        direct = _scaled((1.0, 0.95, 0.9), _unit(rng, 0.0, 0.15))
        clouds = _unit(rng, 0.3, 0.7)
    else:  # bright: a hazy white sky under a high sun
        elevation = _unit(rng, 30, 75)
        horizon = (0.95, 0.96, 1.0)
        zenith = _scaled(horizon, _unit(rng, 0.6, 1.0))
        ambient = _scaled((1.0, 1.0, 1.0), _unit(rng, 0.4, 0.9))
        direct = _scaled((1.0, 0.98, 0.94), _unit(rng, 0.3, 0.8))
        clouds = _unit(rng, 0.0, 0.25)
    return elevation, horizon, zenith, ambient, direct, clouds


def random_look(rng: np.random.Generator, wide: bool = False) -> tuple[Look, np.ndarray]:
    """A random sky and light, and the sun direction (3,) they go with. ``wide``: the skies of
    synth version 4 (:data:`WIDE_SKIES`, horizon from :data:`WIDE_HORIZON_GAIN`)."""
    kinds, chances = (WIDE_SKIES, WIDE_SKY_P) if wide else (SKIES, SKY_P)
    sky = kinds[int(rng.choice(len(kinds), p=chances))]
    elevation, horizon, zenith, ambient, direct, clouds = _sky_light(rng, sky)
    sun = sun_vector(elevation, _unit(rng, 0, 360))
    # Haze is light scattered towards the camera; far surfaces fade into it. Its brightness is
    # drawn relative to a mid-grey surface under this light (albedo 0.35, half lit), from
    # HAZE_GAIN: far surfaces get darker about as often as lighter. Thickness log-uniform
    # from 120 m to 3 km. The sky at the horizon has the same hue at 0.65 to 2.2 times, so it
    # is sometimes darker than the road.
    typical = 0.35 * (luma(ambient) + 0.5 * luma(direct))
    hue = np.asarray(horizon) / max(luma(horizon), 1e-3)
    haze = _scaled(hue, typical * _unit(rng, *(WIDE_HAZE_GAIN if wide else HAZE_GAIN)[sky]))
    if wide:
        low, high = WIDE_HORIZON_GAIN[sky]
        horizon = _scaled(hue, typical * float(np.exp(rng.uniform(np.log(low), np.log(high)))))
    else:
        horizon = _scaled(hue, typical * _unit(rng, 0.65, 2.2))
    look = Look(
        sky=sky,
        horizon=horizon,
        zenith=zenith,
        clouds=clouds,
        ambient=ambient,
        direct=direct,
        haze=haze,
        haze_distance=float(np.exp(rng.uniform(np.log(120.0), np.log(3000.0)))),
        road=_unit(rng, 0.12, 0.72),
        pavement=_scaled((1.0, 0.97, 0.92), _unit(rng, 0.2, 0.75)),
        verge=_scaled((0.55, 0.8, 0.33), _unit(rng, 0.25, 0.9)),
        marking=_unit(rng, 0.55, 0.95),
        window=_unit(rng, 0.4, 2.2),
        road_contrast=_unit(rng, 0.5, 1.8),
        shadows=True,
    )
    return look, sun


def random_photo(rng: np.random.Generator) -> Photo:
    """Random exposure (±1 stop around auto exposure), gamma, white balance, noise and blur."""
    red, blue = (float(2.0 ** rng.uniform(-0.2, 0.2)) for _ in range(2))
    return Photo(
        exposure=float(2.0 ** rng.uniform(-1.0, 1.0)),
        gamma=_unit(rng, 0.8, 1.25),
        white=(red, 1.0, blue),
        noise=_unit(rng, 0.5, 2.5) / 255.0,
        shot=_unit(rng, 0.0, 2e-4),
        blur=0.0 if rng.random() < 0.4 else _unit(rng, 0.3, 0.7),
    )


AUTO_TARGET = 0.38  # mean luminance auto exposure aims at (before the ±1 stop of Photo)
AUTO_GAIN = (0.5, 4.0)  # the range of gains auto exposure may use


def auto_exposure(rgb: np.ndarray) -> float:
    """Gain that brings the mean luminance of ``rgb`` (H,W,3) to ``AUTO_TARGET`` (bounded)."""
    mean = float(np.mean(rgb.reshape(-1, 3) @ _LUMA.astype(np.float32)))
    return float(np.clip(AUTO_TARGET / max(mean, 1e-6), *AUTO_GAIN))


KNEE = 0.8  # above it highlights roll off smoothly towards 1 instead of clipping


def _shoulder(rgb: np.ndarray) -> None:
    """In place: clip below 0, identity up to ``KNEE``, then KNEE + (1-KNEE)·tanh(excess /
    (1-KNEE)): bright surfaces keep their texture (stereo matching needs it), C1-smooth."""
    np.maximum(rgb, 0.0, out=rgb)
    high = rgb > KNEE
    if high.any():
        room = np.float32(1.0 - KNEE)
        rgb[high] = np.float32(KNEE) + room * np.tanh((rgb[high] - np.float32(KNEE)) / room)


@dataclass
class Develop:
    """Applies a :class:`Photo` to the views of a pair; ``noise`` (V,H,W,1) standard normal.

    With ``auto`` the exposure is relative to auto exposure of the first (left) view: both views
    of a pair get the same gain, white balance, gamma and blur, so stereo matching still works.
    """

    photo: Photo
    noise: np.ndarray | None = None
    auto: bool = True

    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        """(V,H,W,3) float32 radiance -> (V,H,W,3) float32 in [0,1], in place where it can."""
        p = self.photo
        gain = auto_exposure(rgb[0]) if self.auto else 1.0
        if p.blur > 0:
            for view in rgb:
                cv2.GaussianBlur(view, (0, 0), p.blur, dst=view, borderType=cv2.BORDER_REFLECT)
        rgb *= np.asarray(p.white, dtype=np.float32) * np.float32(gain * p.exposure)
        if self.noise is not None:
            # Shot noise follows the green channel (one sigma per pixel, not per channel).
            green = np.maximum(rgb[..., 1:2], 0)  # (V,H,W,1)
            green *= np.float32(p.shot)
            green += np.float32(p.noise**2)
            np.sqrt(green, out=green)
            green *= self.noise
            rgb += green
        _shoulder(rgb)
        if p.gamma != 1.0:
            np.power(rgb, np.float32(p.gamma), out=rgb)
        return rgb
