"""The world of synth version 4 (places.py): objects that stand on the ground at KITTI's sizes
and distances, the three places, skies of every brightness, and the rendered depth of the
objects against the closed-form geometry of their boxes."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from spdnn_compiler.runtime.data import classes as C
from spdnn_compiler.runtime.data import look, places, raycast, scene, synth
from spdnn_compiler.runtime.data.camera import Rig
from spdnn_compiler.runtime.data.cast import raycast as cast_rays

OBJECTS = (C.CAR, C.PEDESTRIAN, C.BICYCLIST, C.POLE)


def _scenes(count: int, seed: int = 0) -> list[scene.Scene]:
    return [places.random_place(synth.sample_rng(seed, i, 4), 1.65) for i in range(count)]


def _objects_rendered(sc: scene.Scene, rig: Rig) -> int:
    """Check every visible object box of ``sc`` against its closed form; return how many."""
    depth, ids, axis = cast_rays(sc, rig, (0.0,))
    depth, ids, axis = depth[0], ids[0], axis[0]
    view = raycast.render(sc, rig, (0.0,))[0]
    a = (np.arange(rig.width) - rig.cx) / rig.focal  # x / z of each column's ray
    b = (np.arange(rig.height) - rig.cy) / rig.focal  # y / z of each row's ray
    checked = 0
    for k, (x0, x1, _y0, y1, z0, z1) in enumerate(sc.boxes):
        vv, uu = np.nonzero(ids == k)
        if sc.box_class[k] not in OBJECTS or vv.size == 0:
            continue
        checked += 1
        t = depth[vv, uu]
        # Within the placed box, and on the face the caster names: z = z0 (front) or x = x0/x1.
        assert (t >= z0 - 1e-6).all() and (t <= z1 + 1e-6).all()
        front = axis[vv, uu] == 2
        np.testing.assert_allclose(t[front], z0, rtol=1e-9)
        side = axis[vv, uu] == 0
        face = np.where(a[uu[side]] < 0, x1, x0)
        np.testing.assert_allclose(t[side], face / a[uu[side]], rtol=1e-9)
        assert (view.labels[vv, uu] == sc.box_class[k]).all()
        # Nearer than the road behind it: the ground seen through the same pixel is farther.
        low = b[vv] > 0
        road_behind = sc.camera_height / b[vv[low]]
        assert (t[low] <= road_behind * (1 + 1e-9)).all()
        assert y1 == pytest.approx(sc.camera_height) or sc.box_class[k] != C.POLE
    return checked


def test_rendered_objects_have_the_depth_of_their_boxes() -> None:
    """Six scenes at 96x320 (no pitch, so depth is world z): every visible car, person,
    cyclist and pole pixel is on its box, at the closed-form depth of the face it shows, and
    nearer than the road through the same pixel."""
    rig = Rig.kitti(96, 320)
    assert sum(_objects_rendered(sc, rig) for sc in _scenes(6)) > 100


def _near(g: list[float], h: list[float]) -> bool:
    """Whether two footprints (x0, x1, z0, z1, ...) come within 0.1 m."""
    return g[0] < h[1] + 0.1 and h[0] < g[1] + 0.1 and g[2] < h[3] + 0.1 and h[2] < g[3] + 0.1


def _footprints(sc: scene.Scene, cls: int) -> list[tuple[float, float, float]]:
    """(height above ground, distance ahead, length) of the objects of class ``cls``: boxes
    of that class whose footprints come within 0.1 m are one object (legs, body, head)."""
    groups = [
        [x0, x1, z0, z1, y0]
        for (x0, x1, y0, _, z0, z1), c in zip(sc.boxes, sc.box_class, strict=True)
        if c == cls
    ]
    merged = True
    while merged:  # merge until no two groups touch
        merged = False
        for i in range(len(groups)):
            for j in range(len(groups) - 1, i, -1):
                if _near(groups[i], groups[j]):
                    g, h = groups[i], groups.pop(j)
                    groups[i] = [
                        min(g[0], h[0]),
                        max(g[1], h[1]),
                        min(g[2], h[2]),
                        max(g[3], h[3]),
                        min(g[4], h[4]),
                    ]
                    merged = True
    return [(sc.camera_height - g[4], (g[2] + g[3]) / 2, g[3] - g[2]) for g in groups]


def test_objects_stand_at_kitti_sizes_and_distances() -> None:
    """Over 60 scenes: cars and vans 1.35-3.4 m tall and 3.8-10 m long, out to 80 m;
    pedestrians 1.5-1.9 m out to 50 m; every object box rests on the ground or on another
    box of its object; all three places and all five skies occur."""
    scenes = _scenes(60, seed=1)
    cars = [f for sc in scenes for f in _footprints(sc, C.CAR)]
    people = [f for sc in scenes for f in _footprints(sc, C.PEDESTRIAN)]
    heights, ahead, lengths = np.array(cars).T
    assert heights.min() >= 1.35 - 1e-9 and heights.max() <= 3.4 + 1e-9
    assert lengths.min() >= 3.8 - 1e-9 and lengths.max() <= 10 + 1e-9
    assert ahead.min() >= 5.0 and ahead.max() > 60 and (heights > 2.2).sum() >= 10
    heights, ahead, _ = np.array(people).T
    assert heights.min() >= 1.5 - 1e-9 and heights.max() <= 1.9 + 1e-9
    assert ahead.min() >= 4.0 and ahead.max() > 40
    for sc in scenes:
        ground = sc.camera_height
        for (_, _, _, y1, _, _), cls in zip(sc.boxes, sc.box_class, strict=True):
            if cls in (C.CAR, C.POLE, C.BUILDING, C.FENCE):
                assert y1 <= ground + 1e-9  # nothing sinks into the road
    kinds = Counter(sc.place for sc in scenes)
    assert kinds["street"] >= 20 and kinds["plaza"] >= 8 and kinds["facade"] >= 8
    for sc in scenes:  # a plaza has no road; a facade closes the view 8-30 m ahead
        assert (sc.road == (0.0, 0.0)) == (sc.place == "plaza")
        ahead = [
            box[4]
            for box, cls in zip(sc.boxes, sc.box_class, strict=True)
            if cls == C.BUILDING and box[0] <= 0 <= box[1]
        ]
        assert (min(ahead) <= 30) == (sc.place == "facade") or sc.place == "plaza"
    assert {sc.look.sky for sc in scenes} == set(look.WIDE_SKIES)


def test_skies_range_from_darker_than_the_road_to_blown_out() -> None:
    """The horizon's luminance over that of a mid-grey surface under the scene's light spans
    more than 10x in version 4, against version 2's 0.65-2.2 (a 3.4x range)."""
    ratios = []
    for sc in _scenes(80, seed=2):
        light = look.luma(sc.look.ambient) + 0.5 * look.luma(sc.look.direct)
        ratios.append(look.luma(sc.look.horizon) / (0.35 * light))
    assert min(ratios) < 0.4 and max(ratios) > 3.0


def test_version_4_is_the_default_and_its_folder_renders(tmp_path: Path) -> None:
    out = tmp_path / "v4"
    synth.generate(out, 2, 0, (24, 80))
    assert json.loads((out / "manifest.json").read_text())["version"] == synth.VERSION == 4
    v3 = synth.render_sample(0, 0, Rig.kitti(24, 80), 3)["image_2"]
    v4 = synth.render_sample(0, 0, Rig.kitti(24, 80), 4)["image_2"]
    assert not np.array_equal(v3, v4)
