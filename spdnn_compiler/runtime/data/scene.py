"""Random road-scene geometry: axis-aligned boxes and spheres in the left camera's frame.

Frame: x right, y down, z forward (metres), left camera at the origin, road plane at
y = camera_height. Everything a scene holds is a :class:`Scene`; :mod:`render` draws it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import classes as C
from .look import Look, random_look

# Materials: how render.py shades a primitive (texture, windows, ...).
FACADE_BRICK, FACADE_PLASTER, CAR_BODY, GLASS, TYRE, METAL, SIGN_PAINT, BARK, FOLIAGE = range(9)
FENCE_WOOD, CLOTH = 9, 10
NUM_MATERIALS = 11

CAR_COLOURS = [
    (0.75, 0.1, 0.1),
    (0.1, 0.2, 0.6),
    (0.85, 0.85, 0.85),
    (0.15, 0.15, 0.15),
    (0.5, 0.5, 0.55),
    (0.1, 0.4, 0.2),
    (0.8, 0.6, 0.1),
]
FACADE_COLOURS = [
    (0.75, 0.45, 0.35),
    (0.8, 0.75, 0.65),
    (0.6, 0.6, 0.62),
    (0.85, 0.8, 0.55),
    (0.55, 0.35, 0.3),
    (0.9, 0.9, 0.88),
]
SIGN_COLOURS = [(0.8, 0.1, 0.1), (0.1, 0.25, 0.75), (0.9, 0.75, 0.1)]


@dataclass
class Scene:
    """Primitives plus road layout and lighting of one sample."""

    camera_height: float
    road: tuple[float, float]  # x of the left and right road edges
    lanes: list[float]  # x of the dashed lane boundaries
    pavement: tuple[float, float]  # x of the outer pavement edges (left < road < right)
    sun: np.ndarray  # unit vector towards the sun, (3,)
    boxes: list[tuple[float, float, float, float, float, float]] = field(default_factory=list)
    box_material: list[int] = field(default_factory=list)
    box_class: list[int] = field(default_factory=list)
    box_colour: list[tuple[float, float, float]] = field(default_factory=list)
    box_param: list[tuple[float, float]] = field(default_factory=list)  # window periods (m)
    spheres: list[tuple[float, float, float, float]] = field(default_factory=list)  # x,y,z,r
    sphere_colour: list[tuple[float, float, float]] = field(default_factory=list)
    lane_phase: float = 0.0
    look: Look = field(default_factory=Look)
    # Per-object texture: (contrast, scale, offset in m) of each box, then of each sphere;
    # empty = (1, 1, 0) for all (the fixed textures of hand-made scenes).
    texture: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    place: str = "street"  # version 4 (places.py): "street", "plaza" or "facade"

    def add_box(
        self,
        x: tuple[float, float],
        y: tuple[float, float],
        z: tuple[float, float],
        material: int,
        cls: int,
        colour: tuple[float, float, float],
        param: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        """Append an axis-aligned box ``x0..x1, y0..y1, z0..z1``."""
        self.boxes.append((x[0], x[1], y[0], y[1], z[0], z[1]))
        self.box_material.append(material)
        self.box_class.append(cls)
        self.box_colour.append(colour)
        self.box_param.append(param)


def pick(
    rng: np.random.Generator,
    items: list[tuple[float, float, float]],
    albedo: tuple[float, float] = (0.04, 0.85),
) -> tuple:
    """A random item's hue at a random albedo (luminance) drawn uniformly from ``albedo``:
    near objects are as often bright as dark, whatever their class."""
    item = items[int(rng.integers(len(items)))]
    jitter = rng.uniform(0.85, 1.15, 3).tolist()  # plain floats: this runs ~70 times a scene
    base = [c * j for c, j in zip(item, jitter, strict=True)]
    luma = 0.299 * base[0] + 0.587 * base[1] + 0.114 * base[2]
    gain = float(rng.uniform(*albedo)) / max(luma, 1e-3)
    return tuple(min(max(c * gain, 0.0), 1.0) for c in base)


def texture_params(rng: np.random.Generator, count: int) -> np.ndarray:
    """(count, 3) per-object texture contrast (0.5-1.6, log-uniform), scale (0.6-1.6), offset."""
    contrast = np.exp(rng.uniform(np.log(0.5), np.log(1.6), count))
    scale = rng.uniform(0.6, 1.6, count)
    offset = rng.uniform(0.0, 200.0, count)
    return np.stack([contrast, scale, offset], axis=1)


def random_scene(rng: np.random.Generator, camera_height: float = 1.65) -> Scene:
    """Draw a street: road, lanes, pavements, buildings, cars, poles, signs, trees, people,
    under a random sky and light (look.py) with random albedo and texture per object."""
    look, sun = random_look(rng)
    scene, n_lanes, lane_w, ego = street(rng, camera_height, look, sun)
    z_end = float(rng.uniform(45, 110))
    # Buildings along both sides at varying setbacks, with gaps (fences or trees fill some).
    gaps: list[tuple[int, float, float]] = []
    for side in (-1, 1):
        gaps += building_row(scene, rng, side, z_end)
    cross_row(scene, rng, z_end)
    for side, z0, z1 in gaps:
        maybe_fence(scene, rng, side, z0, z1)
    _add_cars(scene, rng, n_lanes, lane_w, ego, z_end)
    add_street_furniture(scene, rng, z_end)
    scene.texture = texture_params(rng, len(scene.boxes) + len(scene.spheres))
    return scene


def street(
    rng: np.random.Generator, camera_height: float, look: Look, sun: np.ndarray
) -> tuple[Scene, int, float, int]:
    """An empty street under ``look``: its lanes (count, width, the ego lane) and the pavements
    beside the road."""
    n_lanes = int(rng.integers(2, 5))
    lane_w = float(rng.uniform(3.0, 3.8))
    ego = int(rng.integers(n_lanes))
    road_l = -(ego + 0.5) * lane_w + float(rng.uniform(-0.5, 0.5))
    road_r = road_l + n_lanes * lane_w
    pave_l = road_l - float(rng.uniform(1.5, 4.5))
    pave_r = road_r + float(rng.uniform(1.5, 4.5))
    scene = Scene(
        camera_height=camera_height,
        road=(road_l, road_r),
        lanes=[road_l + k * lane_w for k in range(1, n_lanes)],
        pavement=(pave_l, pave_r),
        sun=sun,
        lane_phase=float(rng.uniform(0, 9)),
        look=look,
    )
    return scene, n_lanes, lane_w, ego


def building_row(
    scene: Scene, rng: np.random.Generator, side: int, z_end: float
) -> list[tuple[int, float, float]]:
    """The buildings along one side (``side`` -1 left, 1 right) up to ``z_end``, and a back row
    that closes the view through the gaps; returns the gaps (side, z0, z1)."""
    ground = scene.camera_height
    edge = scene.pavement[0] if side < 0 else scene.pavement[1]
    gaps: list[tuple[int, float, float]] = []
    z = float(rng.uniform(-15, 0))
    while z < z_end:
        length = float(rng.uniform(6, 25))
        if rng.random() < 0.25:
            gaps.append((side, z, z + length))
            z += length
            continue
        setback = float(rng.uniform(0, 5)) if rng.random() < 0.6 else 0.0
        depth, height = float(rng.uniform(8, 15)), float(rng.uniform(4, 25))
        near = edge + side * setback
        x = (near - depth, near) if side < 0 else (near, near + depth)
        material = FACADE_BRICK if rng.random() < 0.5 else FACADE_PLASTER
        windows = (float(rng.uniform(2.0, 4.0)), float(rng.uniform(2.8, 3.6)))
        scene.add_box(
            x,
            (ground - height, ground),
            (z, z + length),
            material,
            C.BUILDING,
            pick(rng, FACADE_COLOURS),
            windows,
        )
        z += length
    back = edge + side * 22.0
    x = (back - 10, back) if side < 0 else (back, back + 10)
    scene.add_box(
        x,
        (ground - float(rng.uniform(10, 30)), ground),
        (-20.0, z_end + 10),
        FACADE_PLASTER,
        C.BUILDING,
        pick(rng, FACADE_COLOURS),
        (3.0, 3.2),
    )
    return gaps


def cross_row(scene: Scene, rng: np.random.Generator, z_end: float) -> None:
    """The cross row of buildings the street ends at."""
    ground = scene.camera_height
    x0 = -80.0
    while x0 < 80:
        width = float(rng.uniform(8, 25))
        height = float(rng.uniform(6, 30))
        scene.add_box(
            (x0, x0 + width),
            (ground - height, ground),
            (z_end, z_end + 12),
            FACADE_BRICK if rng.random() < 0.5 else FACADE_PLASTER,
            C.BUILDING,
            pick(rng, FACADE_COLOURS),
            (float(rng.uniform(2, 4)), 3.2),
        )
        x0 += width


def maybe_fence(scene: Scene, rng: np.random.Generator, side: int, z0: float, z1: float) -> None:
    """Half the gaps between buildings: a fence along the pavement edge."""
    if rng.random() >= 0.5:
        return
    ground = scene.camera_height
    edge = scene.pavement[0] if side < 0 else scene.pavement[1]
    fence_h = float(rng.uniform(1.0, 1.6))
    x = (edge - 0.06, edge) if side < 0 else (edge, edge + 0.06)
    scene.add_box(
        x,
        (ground - fence_h, ground),
        (z0, z1),
        FENCE_WOOD,
        C.FENCE,
        pick(rng, [(0.55, 0.4, 0.25), (0.5, 0.5, 0.5)], (0.08, 0.75)),
        (0.15, 0.0),
    )


def _add_cars(
    scene: Scene, rng: np.random.Generator, n_lanes: int, lane_w: float, ego: int, z_end: float
) -> None:
    """Cars in the lanes (not too close ahead in the ego lane) and parked at the kerbs."""
    ground = scene.camera_height
    road_l, road_r = scene.road
    taken: list[tuple[float, float]] = []  # (x centre, z centre)
    for _ in range(int(rng.integers(2, 10))):
        for _attempt in range(10):
            if rng.random() < 0.35:  # parked
                width = float(rng.uniform(1.6, 1.9))
                xc = road_l + width / 2 + 0.2 if rng.random() < 0.5 else road_r - width / 2 - 0.2
            else:
                lane = int(rng.integers(n_lanes))
                xc = road_l + (lane + 0.5) * lane_w + float(rng.uniform(-0.3, 0.3))
            zc = float(rng.uniform(6, min(z_end - 5, 60)))
            if abs(xc) < lane_w / 2 + 0.9 and zc < 10:
                continue  # nothing sits on the camera's bonnet
            if all(abs(xc - x) > 2.0 or abs(zc - z) > 6.0 for x, z in taken):
                taken.append((xc, zc))
                add_car(scene, rng, xc, zc, ground)
                break


def add_car(
    scene: Scene,
    rng: np.random.Generator,
    xc: float,
    zc: float,
    ground: float,
    size: tuple[float, float] | None = None,
) -> None:
    """A car of boxes: body, cabin, four wheels; ``size`` (width, length), else drawn."""
    if size is None:
        width, length = float(rng.uniform(1.6, 1.9)), float(rng.uniform(3.8, 4.8))
    else:
        width, length = size
    height = float(rng.uniform(1.35, 1.6))
    colour = pick(rng, CAR_COLOURS)
    x0, x1, z0, z1 = xc - width / 2, xc + width / 2, zc - length / 2, zc + length / 2
    belt = ground - 0.62 * height
    scene.add_box((x0, x1), (belt, ground - 0.22), (z0, z1), CAR_BODY, C.CAR, colour)
    scene.add_box(
        (x0 + 0.1, x1 - 0.1),
        (ground - height, belt),
        (z0 + 0.25 * length, z1 - 0.2 * length),
        GLASS,
        C.CAR,
        pick(rng, [(0.2, 0.22, 0.25)], (0.05, 0.45)),
    )
    for wx in ((x0 + 0.03, x0 + 0.28), (x1 - 0.28, x1 - 0.03)):
        for wz in (z0 + 0.75, z1 - 0.75):
            scene.add_box(
                wx, (ground - 0.62, ground), (wz - 0.32, wz + 0.32), TYRE, C.CAR, (0.08, 0.08, 0.08)
            )


def add_street_furniture(scene: Scene, rng: np.random.Generator, z_end: float) -> None:
    """Poles (some with signs), trees and pedestrians on the pavements."""
    road_l, road_r = scene.road
    pave_l, pave_r = scene.pavement
    for side in (-1, 1):
        kerb = road_l if side < 0 else road_r
        outer = pave_l if side < 0 else pave_r
        add_poles(scene, rng, side, kerb, z_end)
        if rng.random() < 0.6:  # a row of trees
            add_trees(scene, rng, kerb, outer, z_end)
        for _ in range(int(rng.integers(0, 4))):
            add_pedestrian(scene, rng, kerb, outer)


def add_poles(scene: Scene, rng: np.random.Generator, side: int, kerb: float, z_end: float) -> None:
    """Poles along one kerb, some with a sign facing the road."""
    ground = scene.camera_height
    # Nothing closer than ~4 m: SGBM's 64 px range at 160x528 ends at f·B / 64 = 2.6 m.
    z = float(rng.uniform(4, 20))
    while z < z_end - 2:
        xc = kerb + side * 0.5
        w = float(rng.uniform(0.12, 0.25))
        height = float(rng.uniform(4, 8))
        scene.add_box(
            (xc - w / 2, xc + w / 2),
            (ground - height, ground),
            (z - w / 2, z + w / 2),
            METAL,
            C.POLE,
            pick(rng, [(0.55, 0.55, 0.58), (0.3, 0.35, 0.3)], (0.08, 0.8)),
        )
        if rng.random() < 0.45:
            s_low = float(rng.uniform(2.0, 3.0))
            sx = xc - side * (w / 2 + 0.35)
            scene.add_box(
                (sx - 0.35, sx + 0.35),
                (ground - s_low - 0.7, ground - s_low),
                (z - w / 2 - 0.06, z - w / 2),
                SIGN_PAINT,
                C.SIGN,
                pick(rng, SIGN_COLOURS, (0.15, 0.8)),
            )
        z += float(rng.uniform(10, 30))


def add_trees(
    scene: Scene, rng: np.random.Generator, kerb: float, outer: float, z_end: float
) -> None:
    """A row of trees (a trunk box under a crown sphere) in the middle of one pavement."""
    ground = scene.camera_height
    z = float(rng.uniform(6, 14))
    while z < z_end - 2:
        xc = (kerb + outer) / 2 + float(rng.uniform(-0.3, 0.3))
        trunk = float(rng.uniform(1.8, 3.0))
        radius = float(rng.uniform(1.2, 2.5))
        scene.add_box(
            (xc - 0.13, xc + 0.13),
            (ground - trunk, ground),
            (z - 0.13, z + 0.13),
            BARK,
            C.TREE,
            pick(rng, [(0.35, 0.25, 0.15), (0.4, 0.38, 0.35)], (0.05, 0.5)),
        )
        scene.spheres.append((xc, ground - trunk - 0.7 * radius, z, radius))
        scene.sphere_colour.append(
            pick(rng, [(0.25, 0.45, 0.15), (0.35, 0.5, 0.2), (0.5, 0.45, 0.15)], (0.08, 0.7))
        )
        z += float(rng.uniform(7, 18))


def add_pedestrian(scene: Scene, rng: np.random.Generator, kerb: float, outer: float) -> None:
    """A pedestrian on one pavement: a body box under a head box."""
    ground = scene.camera_height
    xc = float(rng.uniform(min(kerb, outer) + 0.4, max(kerb, outer) - 0.4))
    zc = float(rng.uniform(5, 40))
    h = float(rng.uniform(1.55, 1.85))
    colour = pick(rng, [(0.2, 0.2, 0.4), (0.6, 0.2, 0.2), (0.3, 0.3, 0.3), (0.7, 0.7, 0.6)])
    scene.add_box(
        (xc - 0.25, xc + 0.25),
        (ground - h + 0.25, ground),
        (zc - 0.15, zc + 0.15),
        CLOTH,
        C.PEDESTRIAN,
        colour,
    )
    scene.add_box(
        (xc - 0.1, xc + 0.1),
        (ground - h, ground - h + 0.25),
        (zc - 0.1, zc + 0.1),
        CLOTH,
        C.PEDESTRIAN,
        pick(rng, [(0.8, 0.65, 0.5), (0.45, 0.3, 0.2)], (0.15, 0.7)),
    )
