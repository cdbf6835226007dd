"""Rendering a :class:`~scene.Scene` from the cameras of the rig: the views are ray cast
(:func:`.cast.raycast`: depth, primitive and face per pixel), then shaded (sky, textured and
lit objects, windows, the ground with its shadows) into colour, depth and labels.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import classes as C
from . import scene as S
from .camera import Rig
from .cast import GROUND_ID, SKY_ID, raycast
from .look import Look
from .shadows import shadow_masks
from .textures import sample, textures


@dataclass
class View:
    """One rendered view: colour (H,W,3) float32 in [0,1], depth (H,W) float32 (inf = sky),
    labels (H,W) uint8."""

    rgb: np.ndarray
    depth: np.ndarray
    labels: np.ndarray


@dataclass
class _Hits:
    """The solid (non-sky) pixels of all views, flattened: where each ray hit what."""

    flat: np.ndarray  # (N,) indices into the (V,H,W) grid
    t: np.ndarray  # (N,) float32 z-depth
    pox: np.ndarray  # (N,) float32 x of the pixel's camera
    px: np.ndarray  # (N,) float32 world hit point
    py: np.ndarray
    pz: np.ndarray
    footprint: np.ndarray  # (N,) metres one pixel covers
    pid: np.ndarray  # (N,) primitive id (GROUND_ID, box k, or len(boxes) + sphere k)
    axis: np.ndarray  # (N,) int8 hit face axis (3: sphere)


def render(
    scene: S.Scene,
    rig: Rig,
    origins: tuple[float, ...],
    develop: Callable[[np.ndarray], np.ndarray] | None = None,
) -> list[View]:
    """Render the cameras at x = ``origins``: colour, exact depth, labels.

    ``develop`` turns the (V,H,W,3) radiance into the image (look.Develop: exposure, noise ...);
    without it the radiance is only clipped to [0,1].
    """
    depth, ids, axis = raycast(scene, rig, origins)
    n, h, w = depth.shape
    tex = textures()
    look = scene.look
    rgb = np.zeros((n, h, w, 3), dtype=np.float32)
    labels = np.full((n, h, w), C.SKY, dtype=np.uint8)
    sky = ids == SKY_ID
    _paint_sky(rgb, sky, rig, look, tex)
    hits = _hits(~sky, depth, ids, axis, rig, origins)
    sun = scene.sun.astype(np.float32)
    lambert = np.empty(hits.t.size, dtype=np.float32)
    colour = np.ones((hits.t.size, 3), dtype=np.float32)
    lab = np.zeros(hits.t.size, dtype=np.uint8)

    ground = hits.pid == GROUND_ID
    if ground.any():
        x, z, fp = hits.px[ground], hits.pz[ground], hits.footprint[ground]
        _shade_ground(scene, x, z, fp, colour, lab, ground, tex)
        lambert[ground] = max(-float(sun[1]), 0.0)
        if look.shadows:
            shade = shadow_masks(scene, rig, origins).reshape(-1)[hits.flat[ground]]  # uint8
            lambert[ground] *= 1 - shade.astype(np.float32) / np.float32(255)
    obj = np.nonzero(~ground)[0]
    oid = hits.pid[obj]
    lab[obj] = np.array(scene.box_class + [C.TREE] * len(scene.spheres), dtype=np.uint8)[oid]
    lambert[obj] = _object_lambert(scene, hits, obj, sun)
    colour[obj] = _object_colours(scene, hits, obj, tex)
    labels.reshape(-1)[hits.flat] = lab

    # Light: ambient plus the sun's Lambertian share; haze: 1 - clear blends to its colour.
    clear = np.exp(-hits.t / np.float32(look.haze_distance))[:, None]  # (N,1)
    light = lambert[:, None] * np.asarray(look.direct, np.float32)  # (N,3)
    light += np.asarray(look.ambient, np.float32)
    light *= clear
    colour *= light
    colour += np.asarray(look.haze, np.float32) * (1 - clear)
    rgb.reshape(-1, 3)[hits.flat] = colour
    rgb = develop(rgb) if develop is not None else np.clip(rgb, 0.0, 1.0, out=rgb)
    depth32 = depth.astype(np.float32)
    return [View(rgb=rgb[i], depth=depth32[i], labels=labels[i]) for i in range(n)]


def _paint_sky(
    rgb: np.ndarray, sky: np.ndarray, rig: Rig, look: Look, tex: dict[str, np.ndarray]
) -> None:
    """Sky: gradient from the horizon (a pitched rig moves it) to the top of the image, plus
    clouds fixed to the pixel grid (same in both views: disparity 0)."""
    _, vv, uu = np.nonzero(sky)
    b, c = rig.ray_rows()
    up_row = np.clip(-(b / c) * rig.focal / max(rig.cy, 1.0), 0, 1)  # (H,) 0 at the horizon
    up = up_row[vv][:, None]
    cloud = tex["plaster"][3, (vv * 3) % 512, (uu * 2) % 512][:, None]
    horizon, zenith = np.array(look.horizon), np.array(look.zenith)
    mod = 1.0 - look.clouds + look.clouds * cloud
    rgb[sky] = ((horizon * (1 - up) + zenith * up) * mod).astype(np.float32)


def _hits(
    solid: np.ndarray,
    depth: np.ndarray,
    ids: np.ndarray,
    axis: np.ndarray,
    rig: Rig,
    origins: tuple[float, ...],
) -> _Hits:
    """World hit points of the ``solid`` (V,H,W) pixels, flattened to int indices (far faster
    than boolean masks on (V,H,W,3))."""
    flat = np.flatnonzero(solid)
    ww, vv, uu = np.unravel_index(flat, solid.shape)
    t = depth.reshape(-1)[flat].astype(np.float32)
    a32 = ((np.arange(rig.width) - rig.cx) / rig.focal).astype(np.float32)
    b, c = rig.ray_rows()
    b32, c32 = b.astype(np.float32), c.astype(np.float32)
    pox = np.asarray(origins, dtype=np.float32)[ww]  # (N,) origin of each pixel's camera
    return _Hits(
        flat=flat,
        t=t,
        pox=pox,
        px=pox + t * a32[uu],
        py=t * b32[vv],
        pz=t if rig.pitch == 0.0 else t * c32[vv],
        footprint=t / np.float32(rig.focal),
        pid=ids.reshape(-1)[flat],
        axis=axis.reshape(-1)[flat],
    )


def _object_lambert(scene: S.Scene, hits: _Hits, obj: np.ndarray, sun: np.ndarray) -> np.ndarray:
    """Lambertian factor of the box and sphere hits ``obj`` (indices into ``hits``)."""
    oid, ax = hits.pid[obj], hits.axis[obj]
    ox_, oy, oz = hits.px[obj], hits.py[obj], hits.pz[obj]
    # Box faces face the camera along the hit axis: normal = -sign(position_k) e_k.
    rel = np.stack([ox_ - hits.pox[obj], oy, oz])  # (3, N) relative to this camera
    boxy = ax < 3
    axk = np.where(boxy, ax, 0)
    pos_k = np.take_along_axis(rel, axk[None, :].astype(np.int64), 0)[0]
    lam = np.maximum(-np.sign(pos_k) * sun[axk], 0.0)
    sph = np.nonzero(~boxy)[0]
    if sph.size:
        spheres = np.array(scene.spheres, dtype=np.float64).reshape(-1, 4)
        sp = spheres[oid[sph] - len(scene.boxes)].astype(np.float32)
        nrm = (np.stack([ox_[sph], oy[sph], oz[sph]], 1) - sp[:, :3]) / sp[:, 3:4]
        lam[sph] = np.maximum(nrm @ sun, 0.0)
    return lam


def _object_colours(
    scene: S.Scene, hits: _Hits, obj: np.ndarray, tex: dict[str, np.ndarray]
) -> np.ndarray:
    """Colour (N,3) of the box and sphere hits ``obj``: base colour times the material texture,
    with windows on facades."""
    oid, ax = hits.pid[obj], hits.axis[obj]
    ox_, oy, oz = hits.px[obj], hits.py[obj], hits.pz[obj]
    mat = np.array(scene.box_material + [S.FOLIAGE] * len(scene.spheres), dtype=np.int32)[oid]
    colours = np.array(scene.box_colour + scene.sphere_colour, dtype=np.float32).reshape(-1, 3)
    # Surface coordinates (s along, t up) in metres, from the world hit point.
    height = np.float32(scene.camera_height) - oy
    along = np.where(ax == 0, oz, ox_ + oz * (ax == 3))
    fp = hits.footprint[obj]
    oc = colours[oid]
    val = np.ones(oid.size, dtype=np.float32)
    # Per-object texture (scene.texture): contrast, scale and offset of the pattern.
    params = scene.texture.astype(np.float32)
    if len(params) != len(colours):
        params = np.tile(np.array([1.0, 1.0, 0.0], np.float32), (len(colours), 1))
    for m in np.unique(mat):
        sel = np.nonzero(mat == m)[0]
        s, tt = along[sel], height[sel]
        contrast, k, o = params[oid[sel]].T  # (3, n) of this material's pixels
        raw = _texture(int(m), s * k + o, tt * k + o, fp[sel] * k, tex)
        raw -= 1
        raw *= contrast
        raw += 1
        val[sel] = np.maximum(raw, 0.05)
        if m in (S.FACADE_BRICK, S.FACADE_PLASTER):
            _paint_windows(scene, oc, sel, oid[sel], ax[sel], s, tt)
    return oc * val[:, None]


def _texture(
    m: int, s: np.ndarray, tt: np.ndarray, f: np.ndarray, tex: dict[str, np.ndarray]
) -> np.ndarray:
    """Texture brightness of material ``m`` at surface coordinates (s, tt), footprint ``f``."""
    if m == S.FACADE_BRICK:
        return sample(tex["brick"], s, tt, f, 128.0)
    if m == S.FACADE_PLASTER:
        return sample(tex["plaster"], s * 1.7, tt * 1.3, f, 90.0)
    if m in (S.CAR_BODY, S.CLOTH, S.SIGN_PAINT, S.METAL):
        return sample(tex["smooth"], s * 1.7, tt * 1.3, f, 90.0)
    if m in (S.BARK, S.FENCE_WOOD):
        v = sample(tex["gravel"], s, tt * 0.3, f, 200.0)
        if m == S.FENCE_WOOD:  # vertical slats
            v *= np.where((s % 0.15) < 0.03, 0.55, 1.0).astype(np.float32)
        return v
    if m == S.FOLIAGE:
        return sample(tex["grass"], s, tt, f, 150.0) * 1.1
    return sample(tex["smooth"], s, tt, f, 60.0) * 0.9  # glass, tyres: dark, faint texture


def _paint_windows(
    scene: S.Scene,
    oc: np.ndarray,
    sel: np.ndarray,
    k: np.ndarray,
    ax: np.ndarray,
    s: np.ndarray,
    tt: np.ndarray,
) -> None:
    """Overwrite ``oc[sel]`` with window glass where facade boxes ``k`` have windows."""
    bounds = np.array(scene.boxes, dtype=np.float64).reshape(-1, 6)
    params = np.array(scene.box_param, dtype=np.float64).reshape(-1, 2)
    corner = np.where(ax == 0, bounds[k, 4], bounds[k, 0]).astype(np.float32)
    ls = s - corner
    # Window periods (m); 0 = a plain facade (NaN-free: the period becomes 1, no window).
    ps, ph = params[k, 0].astype(np.float32), params[k, 1].astype(np.float32)
    plain = (ps <= 0) | (ph <= 0)
    ps, ph = np.where(plain, 1, ps), np.where(plain, 1, ph)
    fs, fh = (ls % ps) / ps, (tt % ph) / ph
    win = (fs > 0.3) & (fs < 0.75) & (fh > 0.35) & (fh < 0.8) & (tt > ph) & (ax != 1)
    win &= ~plain
    wi = np.nonzero(win)[0]
    if wi.size:
        shade = 0.2 + 0.12 * ((np.floor(ls[wi] / ps[wi]) * 7 + np.floor(tt[wi] / ph[wi]) * 3) % 4)
        tint = np.array([0.9, 1.0, 1.15], dtype=np.float32) * np.float32(scene.look.window)
        oc[sel[wi]] = np.minimum(shade[:, None] * tint, 1.0)


def _shade_ground(
    scene: S.Scene,
    x: np.ndarray,
    z: np.ndarray,
    footprint: np.ndarray,
    colour: np.ndarray,
    labels: np.ndarray,
    where: np.ndarray,
    tex: dict[str, np.ndarray],
) -> None:
    """Road (asphalt, lane markings), pavement (paving) and verge (grass) on the ground plane,
    with the albedos and texture contrast of ``scene.look``."""
    look = scene.look
    k = np.float32(look.road_contrast)
    road_l, road_r = scene.road
    pave_l, pave_r = scene.pavement
    road = (x >= road_l) & (x <= road_r)
    pave = ~road & (x >= pave_l) & (x <= pave_r)
    verge = ~road & ~pave
    out = np.empty((x.size, 3), dtype=np.float32)
    lab = np.empty(x.size, dtype=np.uint8)
    r = np.flatnonzero(road)
    xr, zr = x[r], z[r]
    asphalt = sample(tex["gravel"], xr, zr, footprint[r], 220.0)
    asphalt = np.maximum(1 + k * (asphalt - 1), 0.05) * np.float32(look.road)
    dashed = np.zeros(r.size, dtype=bool)
    for lane_x in scene.lanes:
        dashed |= (np.abs(xr - lane_x) < 0.08) & (((zr + scene.lane_phase) % 9.0) < 3.0)
    edge = (np.abs(xr - road_l - 0.25) < 0.08) | (np.abs(xr - road_r + 0.25) < 0.08)
    asphalt[dashed | edge] = look.marking
    out[r] = asphalt[:, None]
    lab[r] = C.ROAD
    p = np.flatnonzero(pave)
    paving = sample(tex["brick"], x[p] * 0.6, z[p] * 0.6, footprint[p], 128.0)
    paving = np.maximum(1 + k * (paving - 1), 0.05)
    out[p] = paving[:, None] * np.array(look.pavement, dtype=np.float32)
    lab[p] = C.PAVEMENT
    g = np.flatnonzero(verge)
    grass = sample(tex["grass"], x[g], z[g], footprint[g], 150.0)
    out[g] = grass[:, None] * np.array(look.verge, dtype=np.float32)
    lab[g] = C.TREE
    colour[where] = out
    labels[where] = lab
