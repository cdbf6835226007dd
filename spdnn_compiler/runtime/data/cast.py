"""Ray casting of a :class:`~scene.Scene` from the cameras of the rig (vectorised numpy).

Pixel (u, v) of a camera at (ox, 0, 0) casts the ray o + t·(a, b, 1) with a = (u - cx)/f and
b = (v - cy)/f, so the ray parameter t *is* the z-depth. A pitched rig turns (a, b, 1) about the
x axis into the world frame (:meth:`Rig.ray_rows`); t stays the camera's z-depth. Each
primitive is only tested inside its projected screen rectangle, which keeps a scene of ~150
primitives at a few ms per view. :mod:`.raycast` shades what is cast here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import scene as S
from .camera import Rig

SKY_ID, GROUND_ID = -2, -1


def _rect(
    rig: Rig, xs: tuple[float, float], ys: tuple[float, float], zs: tuple[float, float]
) -> tuple[int, int, int, int] | None:
    """Screen rectangle (v0, v1, u0, u1) of a box in front of the camera, or None if off-screen.

    A pitched camera sees the box's camera-frame bounding box (a conservative rectangle).
    """
    if rig.pitch != 0.0:
        c, s = np.cos(rig.pitch), np.sin(rig.pitch)
        yc = [c * y - s * z for y in ys for z in zs]
        zc = [s * y + c * z for y in ys for z in zs]
        ys, zs = (min(yc), max(yc)), (min(zc), max(zc))
    z_lo, z_hi = max(zs[0], 0.05), zs[1]
    if z_hi <= 0.05:
        return None
    us = [rig.cx + rig.focal * x / z for x in xs for z in (z_lo, z_hi)]
    vs = [rig.cy + rig.focal * y / z for y in ys for z in (z_lo, z_hi)]
    u0, u1 = max(int(np.floor(min(us))), 0), min(int(np.ceil(max(us))) + 1, rig.width)
    v0, v1 = max(int(np.floor(min(vs))), 0), min(int(np.ceil(max(vs))) + 1, rig.height)
    if u0 >= u1 or v0 >= v1:
        return None
    return v0, v1, u0, u1


@dataclass
class _Rays:
    """The rays of all views: camera x (V,1,1) and their span, directions per column (W,) and
    per row (H,) with their inverses (a direction of exactly 0 nudged to 1e-12)."""

    ox: np.ndarray
    lo: float
    hi: float
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    inv_a: np.ndarray
    inv_b: np.ndarray
    inv_c: np.ndarray


def raycast(
    scene: S.Scene, rig: Rig, origins: tuple[float, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Depth (V,H,W) float64 (inf = sky), primitive id (V,H,W) int32, hit face axis (V,H,W) int8.

    All V cameras (x = ``origins``) are cast together: a primitive's screen rectangle is the union
    over the views, which overlap up to the disparity, so the per-primitive cost is paid once.
    """
    n = len(origins)
    a = (np.arange(rig.width) - rig.cx) / rig.focal  # (W,)
    b, c = rig.ray_rows()  # (H,) world y and z of each row's rays
    depth = np.full((n, rig.height, rig.width), np.inf)
    ids = np.full((n, rig.height, rig.width), SKY_ID, dtype=np.int32)
    axis = np.ones((n, rig.height, rig.width), dtype=np.int8)  # ground and sky: y axis
    below = b > 0
    depth[:, below, :] = (scene.camera_height / b[below])[None, :, None]
    ids[:, below, :] = GROUND_ID
    # Slab tests multiply by 1/direction; a direction of exactly 0 is nudged to 1e-12 so the
    # products become +-1e12-ish "infinities" with the right signs (no division warnings).
    rays = _Rays(
        ox=np.asarray(origins, dtype=np.float64)[:, None, None],  # (V,1,1)
        lo=min(origins),
        hi=max(origins),
        a=a,
        b=b,
        c=c,
        inv_a=1.0 / np.where(a == 0, 1e-12, a),  # (W,)
        inv_b=1.0 / np.where(b == 0, 1e-12, b),  # (H,)
        inv_c=1.0 / c,  # (H,) > 0: every row looks forward (|pitch| << the vertical view)
    )
    for k, box in enumerate(scene.boxes):
        _cast_box(rig, rays, box, k, depth, ids, axis)
    base = len(scene.boxes)
    for k, sphere in enumerate(scene.spheres):
        _cast_sphere(rig, rays, sphere, base + k, depth, ids, axis)
    return depth, ids, axis


def _cast_box(
    rig: Rig,
    rays: _Rays,
    box: tuple[float, float, float, float, float, float],
    k: int,
    depth: np.ndarray,
    ids: np.ndarray,
    axis: np.ndarray,
) -> None:
    """Draw box ``k`` where it is nearer than what is drawn: the slab test inside its screen
    rectangle; the face axis is the slab the ray entered last (x 0, y 1, z 2)."""
    x0, x1, y0, y1, z0, z1 = box
    rect = _rect(rig, (x0 - rays.hi, x1 - rays.lo), (y0, y1), (z0, z1))
    if rect is None:
        return
    v0, v1, u0, u1 = rect
    ia, ib, ic = rays.inv_a[u0:u1], rays.inv_b[v0:v1], rays.inv_c[v0:v1]
    tx0, tx1 = (x0 - rays.ox) * ia, (x1 - rays.ox) * ia  # (V,1,W')
    xn, xf = np.minimum(tx0, tx1), np.maximum(tx0, tx1)
    ty0, ty1 = y0 * ib, y1 * ib  # (H',)
    yn, yf = np.minimum(ty0, ty1), np.maximum(ty0, ty1)
    zn = (z0 * ic)[None, :, None]  # (1,H',1); exactly z0 without pitch
    near = np.maximum(np.maximum(xn, yn[None, :, None]), zn)  # (V,H',W')
    far = np.minimum(np.minimum(xf, yf[None, :, None]), (z1 * ic)[None, :, None])
    region = depth[:, v0:v1, u0:u1]
    hit = (near <= far) & (near > 0) & (near < region)
    if not hit.any():
        return
    face = np.where(near == zn, 2, np.where(yn[None, :, None] >= xn, 1, 0))
    region[hit] = near[hit]
    ids[:, v0:v1, u0:u1][hit] = k
    axis[:, v0:v1, u0:u1][hit] = face[hit]


def _cast_sphere(
    rig: Rig,
    rays: _Rays,
    sphere: tuple[float, float, float, float],
    k: int,
    depth: np.ndarray,
    ids: np.ndarray,
    axis: np.ndarray,
) -> None:
    """Draw sphere ``k`` (primitive id) where it is nearer than what is drawn (axis 3: the
    normal comes from the hit point)."""
    cx, cy, cz, r = sphere
    rect = _rect(rig, (cx - rays.hi - r, cx - rays.lo + r), (cy - r, cy + r), (cz - r, cz + r))
    if rect is None:
        return
    v0, v1, u0, u1 = rect
    da, db = rays.a[u0:u1][None, None, :], rays.b[v0:v1][None, :, None]
    dz = rays.c[v0:v1][None, :, None]
    dd = da * da + db * db + dz * dz  # |dir|^2, (1,H',W')
    ccx = cx - rays.ox  # (V,1,1) centre relative to each camera
    dc = da * ccx + db * cy + dz * cz  # dir . centre, (V,H',W')
    cc = ccx**2 + cy**2 + cz**2 - r * r
    disc = dc * dc - dd * cc
    with np.errstate(invalid="ignore"):
        t = (dc - np.sqrt(disc)) / dd
    region = depth[:, v0:v1, u0:u1]
    hit = (disc >= 0) & (t > 0) & (t < region)
    region[hit] = t[hit]
    ids[:, v0:v1, u0:u1][hit] = k
    axis[:, v0:v1, u0:u1][hit] = 3
