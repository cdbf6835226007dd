"""Cast shadows of a scene's boxes and spheres on the road plane, drawn in image space.

The shadow a convex primitive casts on the ground is the convex hull of its points moved along
the sunlight down to the ground plane. That polygon (clipped to the ground in front of the
camera) is projected into each view and filled with OpenCV, anti-aliased: a few microseconds a
primitive instead of a shadow ray per pixel. Only the ground receives these shadows; object
faces that turn away from the sun are dark by their Lambertian factor.
"""

from __future__ import annotations

import cv2
import numpy as np

from . import scene as S
from .camera import Rig

NEAR_Z = 0.3  # m: the ground polygon is clipped to z >= NEAR_Z (in front of both cameras)
MIN_SUN_ELEVATION = np.sin(np.deg2rad(1.0))  # a sun lower than this casts no drawn shadow
_SHIFT = 4  # fixed-point bits of the polygon vertices (sub-pixel accuracy)


def _to_ground(points: np.ndarray, sun: np.ndarray, ground: float) -> np.ndarray:
    """(N,3) points moved along -sun down to y = ``ground``: their (N,2) ground (x, z)."""
    s = (ground - points[:, 1]) / -sun[1]  # >= 0 for points above the ground
    moved = points - s[:, None] * sun[None, :]
    return moved[:, [0, 2]]


def _clip_near(poly: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman clip of a (K,2) ground polygon (x, z) to z >= NEAR_Z."""
    if (poly[:, 1] >= NEAR_Z).all():
        return poly
    out = []
    for i in range(len(poly)):
        p, q = poly[i], poly[(i + 1) % len(poly)]
        p_in, q_in = p[1] >= NEAR_Z, q[1] >= NEAR_Z
        if p_in:
            out.append(p)
        if p_in != q_in:
            t = (NEAR_Z - p[1]) / (q[1] - p[1])
            out.append(p + t * (q - p))
    return np.array(out).reshape(-1, 2)


def ground_polygons(scene: S.Scene) -> list[np.ndarray]:
    """Ground shadow polygons (K,2) of (x, z), one per primitive that casts one."""
    sun = np.asarray(scene.sun, dtype=np.float64)
    if -sun[1] < MIN_SUN_ELEVATION:
        return []
    ground = scene.camera_height
    shapes = []
    for (x0, x1, y0, y1, z0, z1), material in zip(scene.boxes, scene.box_material, strict=True):
        if y0 >= ground - 1e-3 or material == S.TYRE:
            continue  # flat on the road, or a wheel (inside its car's shadow)
        corners = np.array([(x, y, z) for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)])
        shapes.append(_to_ground(corners, sun, ground))
    if scene.spheres:
        # A sphere's shadow: its silhouette circle (perpendicular to the sun), moved down.
        e1 = np.cross(sun, [1.0, 0.0, 0.0] if abs(sun[0]) < 0.9 else [0.0, 0.0, 1.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(sun, e1)
        ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        ring = np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2  # (16,3)
        for cx, cy, cz, r in scene.spheres:
            shapes.append(_to_ground(np.array([cx, cy, cz]) + r * ring, sun, ground))
    polygons = []
    for points in shapes:
        hull = cv2.convexHull(points.astype(np.float32)).reshape(-1, 2).astype(np.float64)
        clipped = _clip_near(hull)
        if len(clipped) >= 3:
            polygons.append(clipped)
    return polygons


def shadow_masks(scene: S.Scene, rig: Rig, origins: tuple[float, ...]) -> np.ndarray:
    """(V,H,W) uint8: how much of the ground at each pixel is in shadow per view, 0 to 255."""
    n = len(origins)
    masks = np.zeros((n, rig.height, rig.width), dtype=np.uint8)
    polygons = ground_polygons(scene)
    if not polygons:
        return masks
    c, s = np.cos(rig.pitch), np.sin(rig.pitch)
    h = scene.camera_height
    scale = float(1 << _SHIFT)
    for poly in polygons:
        x, z = poly[:, 0], poly[:, 1]
        yc, zc = c * h - s * z, s * h + c * z  # camera frame of the ground points
        # zc >= 0.2 m (NEAR_Z, |pitch| of a few degrees): vertices stay within ~1e6 px.
        v = rig.cy + rig.focal * yc / zc
        for k, ox in enumerate(origins):
            u = rig.cx + rig.focal * (x - ox) / zc
            pts = np.rint(np.stack([u, v], 1) * scale).astype(np.int32)
            cv2.fillConvexPoly(masks[k], pts, 255, lineType=cv2.LINE_AA, shift=_SHIFT)
    return masks
