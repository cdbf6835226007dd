"""The world of synth version 4: streets, open plazas and facades, with objects that stand up
from the ground at KITTI's sizes and distances, under skies of every brightness.

Version 2's street (scene.py) had cars to 60 m and people to 40 m on a road lined by buildings;
a model trained on it saw a vanishing point closed by a cross row 45-110 m ahead and never a
near wall filling the view or an open square. Version 4 draws one of three places:

- ``street`` (50 %): scene.py's road and buildings with the cross row 45-150 m ahead;
- ``plaza`` (25 %): open paving 12-40 m to each side, buildings (some rows missing) 25-120 m
  ahead, so much of the image is ground and sky;
- ``facade`` (25 %): the road ends at a building 8-30 m ahead that fills the view.

On every place: cars (1.6-1.9 m wide, 3.8-4.8 m long, 1.35-1.6 m tall) and vans or lorries
(2.0-2.5 m wide, 5-10 m long, 2.2-3.4 m tall) from 5 to 80 m, pedestrians 1.5-1.9 m tall (legs,
body, head) from 4 to 50 m on the pavements and crossing the road, cyclists, poles 3-9 m,
free-standing walls 1-4 m high along and across the view, trees; the sky is
``look.random_look(wide=True)``. Every object stands on the ground plane (its bottom at
y = camera height). Nothing is nearer than 4 m (SGBM's range, scene.py).
"""

from __future__ import annotations

import numpy as np

from . import classes as C
from . import scene as S
from .look import random_look

PLACES = ("street", "plaza", "facade")
PLACE_P = (0.5, 0.25, 0.25)
FAR = 80.0  # m: KITTI's objects and its depth cap
_WALL_COLOURS = [(0.7, 0.45, 0.35), (0.75, 0.72, 0.65), (0.5, 0.5, 0.52), (0.85, 0.82, 0.7)]
_CLOTHES = [(0.2, 0.2, 0.4), (0.6, 0.2, 0.2), (0.3, 0.3, 0.3), (0.7, 0.7, 0.6), (0.2, 0.45, 0.3)]
_SKIN = [(0.8, 0.65, 0.5), (0.45, 0.3, 0.2), (0.65, 0.48, 0.35)]


def random_place(rng: np.random.Generator, camera_height: float = 1.65) -> S.Scene:
    """One scene of version 4 (see the module docstring)."""
    look, sun = random_look(rng, wide=True)
    place = PLACES[int(rng.choice(len(PLACES), p=PLACE_P))]
    scene, n_lanes, lane_w, _ego = S.street(rng, camera_height, look, sun)
    scene.place = place
    if place == "plaza":
        half = (float(rng.uniform(12, 40)), float(rng.uniform(12, 40)))
        scene.road, scene.lanes = (0.0, 0.0), []
        scene.pavement = (-half[0], half[1])
        z_end = float(rng.uniform(25, 120))
    else:
        z_end = float(rng.uniform(45, 150) if place == "street" else rng.uniform(8, 30))
    gaps: list[tuple[int, float, float]] = []
    for side in (-1, 1):
        if place != "plaza" or rng.random() < 0.6:
            gaps += S.building_row(scene, rng, side, z_end)
    S.cross_row(scene, rng, z_end)
    for side, z0, z1 in gaps:
        if rng.random() < 0.5:
            _wall(scene, rng, side, z0, z1)
        else:
            S.maybe_fence(scene, rng, side, z0, z1)
    reach = min(z_end - 2.0, FAR)
    if place == "plaza":
        _plaza_objects(scene, rng, reach)
    else:
        _traffic(scene, rng, n_lanes, lane_w, reach)
        _pavement_objects(scene, rng, reach)
    scene.texture = S.texture_params(rng, len(scene.boxes) + len(scene.spheres))
    return scene


def _free(taken: list[tuple[float, float, float, float]], box: tuple[float, ...]) -> bool:
    """Whether the footprint (x0, x1, z0, z1) ``box`` keeps 0.3 m from every taken one; if so
    it is taken."""
    x0, x1, z0, z1 = box
    for a0, a1, b0, b1 in taken:
        if x0 < a1 + 0.3 and a0 < x1 + 0.3 and z0 < b1 + 0.3 and b0 < z1 + 0.3:
            return False
    taken.append((x0, x1, z0, z1))
    return True


def _traffic(
    scene: S.Scene, rng: np.random.Generator, n_lanes: int, lane_w: float, reach: float
) -> None:
    """Rows of parked cars, then cars, vans and cyclists in the lanes and at the kerbs, 5 m to
    ``reach``, and people crossing the road."""
    road_l, road_r = scene.road
    taken: list[tuple[float, float, float, float]] = []
    if reach <= 6.0:
        return
    for side, kerb in ((-1, road_l), (1, road_r)):
        if rng.random() < 0.4 and abs(kerb) > 2.8:  # not in the camera's own lane
            _parked_row(scene, rng, side, taken, reach)
    for _ in range(int(rng.integers(3, 14))):
        kind = rng.random()
        width = float(rng.uniform(2.0, 2.5) if kind < 0.2 else rng.uniform(1.6, 1.9))
        length = float(rng.uniform(5, 10) if kind < 0.2 else rng.uniform(3.8, 4.8))
        if rng.random() < 0.3:  # parked at a kerb
            xc = road_l + width / 2 + 0.2 if rng.random() < 0.5 else road_r - width / 2 - 0.2
        else:
            lane = int(rng.integers(n_lanes))
            xc = road_l + (lane + 0.5) * lane_w + float(rng.uniform(-0.3, 0.3))
        zc = float(rng.uniform(5.0 + length / 2, max(reach, 5.5 + length / 2)))
        if abs(xc) < lane_w / 2 + 1.0 and zc - length / 2 < 8.0:
            continue  # nothing on the camera's bonnet
        if zc + length / 2 > reach:
            continue  # nor inside the building the street ends at
        if not _free(taken, (xc - width / 2, xc + width / 2, zc - length / 2, zc + length / 2)):
            continue
        if kind < 0.2:
            _van(scene, rng, xc, zc, width, length)
        elif kind < 0.27:
            _cyclist(scene, rng, xc, zc)
        else:
            S.add_car(scene, rng, xc, zc, scene.camera_height, (width, length))
    for _ in range(int(rng.integers(0, 4))):  # crossing the road
        xc, zc = float(rng.uniform(road_l + 0.4, road_r - 0.4)), float(rng.uniform(6, reach))
        if abs(xc) > 1.5 or zc > 10.0:
            if _free(taken, (xc - 0.3, xc + 0.3, zc - 0.2, zc + 0.2)):
                _person(scene, rng, xc, zc)


def _parked_row(
    scene: S.Scene,
    rng: np.random.Generator,
    side: int,
    taken: list[tuple[float, float, float, float]],
    reach: float,
) -> None:
    """Cars parked nose to tail along one kerb (KITTI's residential streets), 0.4-2.5 m apart
    with a free space now and then, from 6-15 m ahead to ``reach``."""
    kerb = scene.road[0] if side < 0 else scene.road[1]
    z = float(rng.uniform(6, 15))
    while True:
        width, length = float(rng.uniform(1.6, 1.9)), float(rng.uniform(3.8, 4.8))
        if z + length > reach:
            return
        xc, zc = kerb - side * (width / 2 + 0.2), z + length / 2
        box = (xc - width / 2, xc + width / 2, z, z + length)
        if rng.random() < 0.85 and _free(taken, box):
            S.add_car(scene, rng, xc, zc, scene.camera_height, (width, length))
        z += length + float(rng.uniform(0.4, 2.5))


def _pavement_objects(scene: S.Scene, rng: np.random.Generator, reach: float) -> None:
    """Poles (some with signs), trees and people on both pavements, out to ``reach``."""
    for side in (-1, 1):
        kerb = scene.road[0] if side < 0 else scene.road[1]
        outer = scene.pavement[0] if side < 0 else scene.pavement[1]
        S.add_poles(scene, rng, side, kerb, reach + 2.0)
        if rng.random() < 0.6:
            S.add_trees(scene, rng, kerb, outer, reach + 2.0)
        lo, hi = min(kerb, outer) + 0.4, max(kerb, outer) - 0.4
        for _ in range(int(rng.integers(0, 7))):
            if hi > lo and reach > 4.5:
                _person(scene, rng, float(rng.uniform(lo, hi)), float(rng.uniform(4, reach)))


def _plaza_objects(scene: S.Scene, rng: np.random.Generator, reach: float) -> None:
    """People, parked cars, lamp posts, trees and low walls scattered over an open square."""
    left, right = scene.pavement
    taken: list[tuple[float, float, float, float]] = [(-1.2, 1.2, -5.0, 4.5)]  # the camera
    ground = scene.camera_height
    for _ in range(int(rng.integers(3, 16))):
        xc, zc = float(rng.uniform(left + 1, right - 1)), float(rng.uniform(4, reach))
        if _free(taken, (xc - 0.3, xc + 0.3, zc - 0.2, zc + 0.2)):
            _person(scene, rng, xc, zc)
    for _ in range(int(rng.integers(0, 6))):
        xc, zc = float(rng.uniform(left + 2, right - 2)), float(rng.uniform(7, reach - 2.5))
        if _free(taken, (xc - 1.0, xc + 1.0, zc - 2.5, zc + 2.5)):
            S.add_car(scene, rng, xc, zc, ground)
    for _ in range(int(rng.integers(1, 7))):
        xc, zc = float(rng.uniform(left + 1, right - 1)), float(rng.uniform(5, reach))
        if _free(taken, (xc - 0.2, xc + 0.2, zc - 0.2, zc + 0.2)):
            _pole(scene, rng, xc, zc)
    for _ in range(int(rng.integers(0, 4))):
        x0, z0 = float(rng.uniform(left + 1, right - 6)), float(rng.uniform(6, reach))
        along_z = rng.random() < 0.5
        size = float(rng.uniform(2, 12))
        x1, z1 = (x0 + 0.3, z0 + size) if along_z else (x0 + size, z0 + 0.3)
        if _free(taken, (x0, x1, z0, z1)):
            height = float(rng.uniform(0.5, 2.5))
            colour = S.pick(rng, _WALL_COLOURS, (0.1, 0.8))
            scene.add_box(
                (x0, x1),
                (ground - height, ground),
                (z0, z1),
                S.FACADE_BRICK,
                C.FENCE if height < 1.2 else C.BUILDING,
                colour,
            )


def _wall(scene: S.Scene, rng: np.random.Generator, side: int, z0: float, z1: float) -> None:
    """A brick or plaster wall 1-4 m high along the pavement's outer edge, in a gap between
    buildings (a receding textured surface)."""
    ground = scene.camera_height
    edge = scene.pavement[0] if side < 0 else scene.pavement[1]
    x = (edge - 0.3, edge) if side < 0 else (edge, edge + 0.3)
    height = float(rng.uniform(1.0, 4.0))
    material = S.FACADE_BRICK if rng.random() < 0.6 else S.FACADE_PLASTER
    colour = S.pick(rng, _WALL_COLOURS, (0.08, 0.85))
    scene.add_box(x, (ground - height, ground), (z0, z1), material, C.BUILDING, colour)


def _van(
    scene: S.Scene, rng: np.random.Generator, xc: float, zc: float, width: float, length: float
) -> None:
    """A van or lorry: a cargo box behind a lower cab, on four wheels."""
    ground = scene.camera_height
    height = float(rng.uniform(2.2, 3.4))
    x0, x1, z0, z1 = xc - width / 2, xc + width / 2, zc - length / 2, zc + length / 2
    cab = min(2.2, 0.35 * length)
    colour = S.pick(rng, S.CAR_COLOURS)
    body = S.pick(rng, S.CAR_COLOURS + [(0.9, 0.9, 0.9)] * 3)
    scene.add_box(
        (x0, x1), (ground - height, ground - 0.45), (z0 + cab, z1), S.CAR_BODY, C.CAR, body
    )
    cab_top = ground - min(height, 2.3)
    scene.add_box(
        (x0, x1), (cab_top + 0.8, ground - 0.45), (z0, z0 + cab), S.CAR_BODY, C.CAR, colour
    )
    glass = S.pick(rng, [(0.2, 0.22, 0.25)], (0.05, 0.45))
    scene.add_box(
        (x0 + 0.05, x1 - 0.05),
        (cab_top, cab_top + 0.8),
        (z0 + 0.1, z0 + cab),
        S.GLASS,
        C.CAR,
        glass,
    )
    for wx in ((x0 + 0.03, x0 + 0.33), (x1 - 0.33, x1 - 0.03)):
        for wz in (z0 + 0.8, z1 - 0.9):
            scene.add_box(
                wx, (ground - 0.8, ground), (wz - 0.4, wz + 0.4), S.TYRE, C.CAR, (0.08, 0.08, 0.08)
            )


def _person(scene: S.Scene, rng: np.random.Generator, xc: float, zc: float) -> None:
    """A pedestrian 1.5-1.9 m tall: two legs, a body and a head (facing the camera or side on)."""
    ground = scene.camera_height
    h = float(rng.uniform(1.5, 1.9))
    side_on = rng.random() < 0.5
    wx, wz = (0.18, 0.25) if side_on else (0.25, 0.15)  # half sizes of the body
    clothes = S.pick(rng, _CLOTHES)
    trousers = S.pick(rng, _CLOTHES, (0.04, 0.6))
    hip = ground - 0.47 * h
    for k in (-1, 1):
        lx = xc + (0 if side_on else k * 0.11)
        lz = zc + (k * 0.12 if side_on else 0)
        scene.add_box(
            (lx - 0.08, lx + 0.08),
            (hip, ground),
            (lz - 0.08, lz + 0.08),
            S.CLOTH,
            C.PEDESTRIAN,
            trousers,
        )
    neck = ground - h + 0.24
    scene.add_box(
        (xc - wx, xc + wx), (neck, hip), (zc - wz, zc + wz), S.CLOTH, C.PEDESTRIAN, clothes
    )
    skin = S.pick(rng, _SKIN, (0.15, 0.7))
    scene.add_box(
        (xc - 0.1, xc + 0.1), (ground - h, neck), (zc - 0.1, zc + 0.1), S.CLOTH, C.PEDESTRIAN, skin
    )


def _cyclist(scene: S.Scene, rng: np.random.Generator, xc: float, zc: float) -> None:
    """A cyclist riding along the road: a bicycle (wheels, frame) under a rider's body."""
    ground = scene.camera_height
    metal = S.pick(rng, [(0.1, 0.1, 0.1), (0.6, 0.1, 0.1), (0.2, 0.3, 0.6)], (0.04, 0.6))
    for wz in (zc - 0.55, zc + 0.55):
        scene.add_box(
            (xc - 0.03, xc + 0.03),
            (ground - 0.68, ground),
            (wz - 0.34, wz + 0.34),
            S.TYRE,
            C.BICYCLIST,
            (0.08, 0.08, 0.08),
        )
    scene.add_box(
        (xc - 0.03, xc + 0.03),
        (ground - 0.9, ground - 0.4),
        (zc - 0.5, zc + 0.5),
        S.METAL,
        C.BICYCLIST,
        metal,
    )
    top = ground - float(rng.uniform(1.6, 1.85))
    scene.add_box(
        (xc - 0.2, xc + 0.2),
        (top + 0.24, ground - 0.9),
        (zc - 0.2, zc + 0.2),
        S.CLOTH,
        C.BICYCLIST,
        S.pick(rng, _CLOTHES),
    )
    scene.add_box(
        (xc - 0.1, xc + 0.1),
        (top, top + 0.24),
        (zc - 0.1, zc + 0.1),
        S.CLOTH,
        C.BICYCLIST,
        S.pick(rng, _SKIN, (0.15, 0.7)),
    )


def _pole(scene: S.Scene, rng: np.random.Generator, xc: float, zc: float) -> None:
    """A lamp post or bollard-topped pole 3-9 m tall."""
    ground = scene.camera_height
    w = float(rng.uniform(0.1, 0.3))
    height = float(rng.uniform(3, 9))
    scene.add_box(
        (xc - w / 2, xc + w / 2),
        (ground - height, ground),
        (zc - w / 2, zc + w / 2),
        S.METAL,
        C.POLE,
        S.pick(rng, [(0.55, 0.55, 0.58), (0.3, 0.35, 0.3)], (0.08, 0.8)),
    )
