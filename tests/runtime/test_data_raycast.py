"""The ray caster against closed-form geometry: a fronto-parallel wall, the ground, a sphere,
a pitched rig, and the ground shadow of a box."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from spdnn_compiler.runtime.data import classes, raycast, scene, shadows
from spdnn_compiler.runtime.data.camera import Rig, depth_to_disparity


def _empty(rig: Rig) -> scene.Scene:
    return scene.Scene(
        camera_height=rig.camera_height,
        road=(-5.0, 5.0),
        lanes=[0.0],
        pavement=(-500.0, 500.0),  # no grass verge: TREE labels are the sphere's
        sun=np.array([0.0, -1.0, 0.0]),
    )


def test_fronto_parallel_wall_and_ground() -> None:
    rig = Rig.kitti(64, 212)
    sc = _empty(rig)
    sc.add_box(
        (-100, 100),
        (-50, rig.camera_height),
        (20.0, 25.0),
        scene.FACADE_PLASTER,
        classes.BUILDING,
        (0.5, 0.5, 0.5),
    )
    left, right = raycast.render(sc, rig, (0.0, rig.baseline))
    v = np.arange(rig.height)[:, None] + np.zeros(rig.width)
    with np.errstate(divide="ignore"):
        ground = np.where(v > rig.cy, rig.camera_height * rig.focal / (v - rig.cy), np.inf)
    expected = np.minimum(ground, 20.0)  # the wall at z = 20 m hides the ground beyond it
    for view in (left, right):
        np.testing.assert_allclose(view.depth, expected, rtol=1e-5)
    disp = depth_to_disparity(left.depth, rig.focal, rig.baseline)
    wall = expected == 20.0
    np.testing.assert_allclose(disp[wall], rig.focal * rig.baseline / 20.0, rtol=1e-5)
    assert (left.labels[wall] == classes.BUILDING).all()
    assert set(np.unique(left.labels[~wall]).tolist()) <= {classes.ROAD, classes.PAVEMENT}


def test_sky_is_infinite_and_identical_in_both_views() -> None:
    rig = Rig.kitti(64, 212)
    left, right = raycast.render(_empty(rig), rig, (0.0, rig.baseline))
    sky = left.labels == classes.SKY
    assert sky[: int(rig.cy)].all() and np.isinf(left.depth[sky]).all()
    np.testing.assert_array_equal(left.rgb[sky], right.rgb[sky])  # disparity 0


def test_sphere_depth_is_the_closed_form() -> None:
    rig = Rig.kitti(64, 212)
    sc = _empty(rig)
    sc.spheres.append((0.0, -1.0, 15.0, 2.0))
    sc.sphere_colour.append((0.2, 0.5, 0.2))
    (view,) = raycast.render(sc, rig, (0.0,))
    # Centre pixel of the sphere: the ray through (0, -1, 15) enters at distance 2 before it.
    u = int(round(rig.cx))
    v = int(round(rig.cy - rig.focal / 15.0))
    a, b = (u - rig.cx) / rig.focal, (v - rig.cy) / rig.focal
    d = np.array([a, b, 1.0])
    c = np.array([0.0, -1.0, 15.0])
    dc, dd = d @ c, d @ d
    t = (dc - np.sqrt(dc * dc - dd * (c @ c - 4.0))) / dd
    assert view.depth[v, u] == pytest.approx(t, rel=1e-5)
    assert view.labels[v, u] == classes.TREE
    assert (view.labels == classes.TREE).sum() == pytest.approx(
        np.pi * (rig.focal * 2.0 / np.sqrt(15.0**2 - 4.0)) ** 2, rel=0.1
    )


def test_pitched_rig_sees_ground_and_wall_where_the_rotation_puts_them() -> None:
    """Pitch p (looking down): row v's ray is (b cos p + sin p, cos p - b sin p) in (y, z)."""
    pitch = np.deg2rad(2.0)
    rig = dataclasses.replace(Rig.kitti(64, 212), pitch=pitch, camera_height=1.8)
    sc = _empty(rig)
    sc.add_box(
        (-100, 100),
        (-50, rig.camera_height),
        (20.0, 25.0),
        scene.FACADE_PLASTER,
        classes.BUILDING,
        (0.5, 0.5, 0.5),
    )
    (view,) = raycast.render(sc, rig, (0.0,))
    b = (np.arange(rig.height) - rig.cy) / rig.focal
    yw, zw = b * np.cos(pitch) + np.sin(pitch), np.cos(pitch) - b * np.sin(pitch)
    with np.errstate(divide="ignore"):
        ground = np.where(yw > 0, rig.camera_height / yw, np.inf)  # camera z-depth
    wall = 20.0 / zw  # the world plane z = 20 m, as camera z-depth
    expected = np.minimum(ground, wall)[:, None] + np.zeros(rig.width)
    np.testing.assert_allclose(view.depth, expected, rtol=1e-5)
    # The horizon moves up by f·tan(p): rows above it that see no wall would be sky.
    assert (yw > 0).sum() > (b > 0).sum()


def test_ground_shadow_of_a_floating_box_under_a_high_sun() -> None:
    """Sun straight overhead: the shadow is the box's footprint on the road."""
    rig = Rig.kitti(64, 212)
    sc = _empty(rig)
    sc.sun = np.array([0.0, -1.0, 0.0])
    h = rig.camera_height
    sc.add_box((-1.0, 1.5), (h - 3, h - 2), (8.0, 14.0), scene.SIGN_PAINT, classes.SIGN, (1, 0, 0))
    (mask,) = shadows.shadow_masks(sc, rig, (0.0,))
    v, u = np.mgrid[0 : rig.height, 0 : rig.width]
    b = (v - rig.cy) / rig.focal
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(b > 0, h / b, np.inf)
        x = (u - rig.cx) / rig.focal * z
    inside = (x > -1.0) & (x < 1.5) & (z > 8.0) & (z < 14.0)
    assert inside.sum() > 50
    agree = (mask > 127) == inside  # uint8 coverage, 255 = full shadow
    assert agree.mean() > 0.98 and (mask[inside] > 127).mean() > 0.9
    assert shadows.shadow_masks(sc, rig, (0.0, rig.baseline)).shape == (2, rig.height, rig.width)


def test_shadow_darkens_only_the_ground_in_shadow() -> None:
    rig = Rig.kitti(64, 212)
    lit, shaded = (_empty(rig) for _ in range(2))
    for sc in (lit, shaded):
        sc.sun = np.array([0.0, -1.0, 0.0])
        sc.look = dataclasses.replace(sc.look, shadows=sc is shaded)
        h = rig.camera_height
        sc.add_box((-1.0, 1.5), (h - 3, h - 2), (8.0, 14.0), scene.METAL, classes.SIGN, (1, 0, 0))
    (a,) = raycast.render(lit, rig, (0.0,))
    (b,) = raycast.render(shaded, rig, (0.0,))
    np.testing.assert_array_equal(a.depth, b.depth)
    darker = b.rgb.sum(-1) < a.rgb.sum(-1) - 1e-3
    assert darker.any() and (a.labels[darker] == classes.ROAD).all()
