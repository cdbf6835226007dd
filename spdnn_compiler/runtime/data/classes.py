"""Semantic classes of the synthetic scenes (CamVid's 11 road-scene classes plus void)."""

from __future__ import annotations

# id -> name; ids are what ``semantic/*.png`` (8-bit) stores. 255 = void (never rendered).
CLASSES: dict[int, str] = {
    0: "sky",
    1: "building",
    2: "pole",
    3: "road",
    4: "pavement",
    5: "tree",
    6: "sign",
    7: "fence",
    8: "car",
    9: "pedestrian",
    10: "bicyclist",
}
SKY, BUILDING, POLE, ROAD, PAVEMENT, TREE, SIGN, FENCE, CAR, PEDESTRIAN, BICYCLIST = range(11)
VOID = 255
NUM_CLASSES = len(CLASSES)
