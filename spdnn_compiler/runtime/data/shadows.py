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


# The 8 corners of a box (x0, x1, y0, y1, z0, z1) as column indices into its row.
_CORNERS = np.array([(x, y, z) for x in (0, 1) for y in (2, 3) for z in (4, 5)])


def ground_shapes(scene: S.Scene) -> list[np.ndarray]:
    """(K,P,2) ground (x, z) of the points of each casting primitive moved down along the sun
    (boxes: 8 corners; spheres: 16 points of the silhouette circle); their convex hulls are
    the shadows. Empty when the sun is (nearly) at the horizon."""
    sun = np.asarray(scene.sun, dtype=np.float64)
    if -sun[1] < MIN_SUN_ELEVATION:
        return []
    ground = scene.camera_height
    boxes = np.array(scene.boxes, dtype=np.float64).reshape(-1, 6)
    material = np.array(scene.box_material, dtype=np.int64)
    # Flat on the road casts nothing; a wheel's shadow lies inside its car's.
    keep = (boxes[:, 2] < ground - 1e-3) & (material != S.TYRE)
    shapes = []
    if keep.any():
        corners = boxes[keep][:, _CORNERS]  # (B,8,3)
        shapes.append(_to_ground(corners.reshape(-1, 3), sun, ground).reshape(-1, 8, 2))
    if scene.spheres:
        # A sphere's shadow: its silhouette circle (perpendicular to the sun), moved down.
        e1 = np.cross(sun, [1.0, 0.0, 0.0] if abs(sun[0]) < 0.9 else [0.0, 0.0, 1.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(sun, e1)
        ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        ring = np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2  # (16,3)
        spheres = np.array(scene.spheres, dtype=np.float64).reshape(-1, 4)
        points = spheres[:, None, :3] + spheres[:, None, 3:] * ring[None]  # (S,16,3)
        shapes.append(_to_ground(points.reshape(-1, 3), sun, ground).reshape(-1, 16, 2))
    return shapes


def shadow_masks(scene: S.Scene, rig: Rig, origins: tuple[float, ...]) -> np.ndarray:
    """(V,H,W) uint8: how much of the ground at each pixel is in shadow per view, 0 to 255.

    A shape wholly in front of the camera (z >= NEAR_Z) is projected point by point and its
    hull taken in the image (the ground-to-image map keeps convex sets convex there); one that
    reaches behind is clipped on the ground first.
    """
    masks = np.zeros((len(origins), rig.height, rig.width), dtype=np.uint8)
    for shape in ground_shapes(scene):
        front = (shape[:, :, 1] >= NEAR_Z).all(axis=1)
        for k, ox in enumerate(origins):
            pts = _project(rig, scene.camera_height, shape[front], ox)  # (K,P,2) int32
            for poly in pts:
                hull = cv2.convexHull(poly)
                cv2.fillConvexPoly(masks[k], hull, 255, lineType=cv2.LINE_AA, shift=_SHIFT)
        for points in shape[~front]:
            hull = cv2.convexHull(points.astype(np.float32)).reshape(-1, 2).astype(np.float64)
            clipped = _clip_near(hull)
            if len(clipped) < 3:
                continue
            for k, ox in enumerate(origins):
                poly = _project(rig, scene.camera_height, clipped[None], ox)[0]
                cv2.fillConvexPoly(masks[k], poly, 255, lineType=cv2.LINE_AA, shift=_SHIFT)
    return masks


def _project(rig: Rig, height: float, ground: np.ndarray, ox: float) -> np.ndarray:
    """(..., 2) ground (x, z) in front of a camera at x = ``ox`` -> fixed-point pixels int32."""
    c, s = np.cos(rig.pitch), np.sin(rig.pitch)
    x, z = ground[..., 0], ground[..., 1]
    yc, zc = c * height - s * z, s * height + c * z  # camera frame of the ground points
    # zc >= 0.2 m (NEAR_Z, |pitch| of a few degrees): vertices stay within ~1e6 px.
    u = rig.cx + rig.focal * (x - ox) / zc
    v = rig.cy + rig.focal * yc / zc
    return np.rint(np.stack([u, v], -1) * float(1 << _SHIFT)).astype(np.int32)
