"""The ray caster against closed-form geometry: a fronto-parallel wall, the ground, a sphere."""

from __future__ import annotations

import numpy as np
import pytest

from spdnn_compiler.runtime.data import classes, raycast, scene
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
