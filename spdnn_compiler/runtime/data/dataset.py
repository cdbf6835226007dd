"""The PyTorch ``Dataset`` for training and evaluation on a synth or KITTI stereo folder.

The folder's layout, split, maps and calibration come from :func:`sources.open_source`: on a
real KITTI folder the ground truth ("exact" and "lidar" alike) is the sparse ``disp_occ_0``
converted to depth with each frame's calibration, and the split is a seeded 70/20/10 one.

Each item is a dict of tensors at ``size`` (default 80x264, the paper's input size):

- ``input``  (C,H,W) float32 in [0,1]: gray = left image / 255; with ``inputs="gray+seg"`` a
  second channel = class id / (NUM_CLASSES - 1) (classes.py).
- ``target`` (1,H,W) float32: the chosen target's depth normalised as clip(z / 80 m, 0, 1)
  (docs/data.md, "Target normalisation"); 0 where ``target_valid`` is False;
  :func:`denormalise_depth` inverts it.
- ``target_valid`` (1,H,W) bool: pixels the target covers (raw has holes, lidar is sparse).
- ``depth`` (1,H,W) float32: the ground truth for metrics in metres (exact or lidar), 0 = invalid;
  ``valid`` (1,H,W) bool is ``depth > 0``.
- ``name`` (str) and ``flip`` (tuple[bool, bool]: horizontal, vertical).

Resizing: images with area averaging, labels and dense depth maps with nearest neighbour (never
a depth that blends a car into the building behind it); sparse lidar depth with a masked area
average (every low-resolution pixel that held a return keeps one).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from ...errors import DataError, Location
from .camera import MAX_DEPTH, normalise_depth
from .classes import NUM_CLASSES
from .io import read_gray, read_labels
from .sources import open_source

Inputs = Literal["gray", "gray+seg"]
Target = Literal["raw", "post", "exact", "lidar"]
Truth = Literal["exact", "lidar"]
Augment = Literal["none", "random", "expand"]

_TARGETS = ("raw", "post", "exact", "lidar")
_FLIPS = ((False, False), (True, False), (False, True), (True, True))


def resize_depth(depth: np.ndarray, size: tuple[int, int], sparse: bool) -> np.ndarray:
    """Resize a depth map (0 = invalid) to ``size`` (H,W): nearest, or masked area if sparse."""
    h, w = size
    if depth.shape == (h, w):
        return depth
    if not sparse:
        return cv2.resize(depth, (w, h), interpolation=cv2.INTER_NEAREST)
    valid = (depth > 0).astype(np.float32)
    total = cv2.resize(depth * valid, (w, h), interpolation=cv2.INTER_AREA)
    weight = cv2.resize(valid, (w, h), interpolation=cv2.INTER_AREA)
    return np.where(weight > 1e-6, total / np.maximum(weight, 1e-6), 0.0).astype(np.float32)


class DepthDataset(Dataset[dict[str, Any]]):
    """Monocular depth samples of a synth or KITTI stereo folder (targets from ``data targets``).

    ``augment``: "none"; "random" (each flip with p = 0.5, drawn from (seed, epoch, index) so
    workers agree; call :meth:`set_epoch`); "expand" (the paper's fourfold set: every sample
    as is, flipped horizontally, vertically, and both).
    """

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        inputs: Inputs = "gray",
        target: Target = "post",
        size: tuple[int, int] = (80, 264),
        augment: Augment = "none",
        truth: Truth = "exact",
        seed: int = 0,
        skip_bad: bool = False,
        max_depth: float = MAX_DEPTH,
    ) -> None:
        self.source = open_source(Path(root))
        self.root = self.source.root
        if inputs not in ("gray", "gray+seg"):
            raise ValueError(f"inputs must be 'gray' or 'gray+seg', got {inputs!r}")
        if target not in _TARGETS:
            raise ValueError(f"target must be one of {', '.join(_TARGETS)}, got {target!r}")
        if truth not in ("exact", "lidar"):
            raise ValueError(f"truth must be 'exact' or 'lidar', got {truth!r}")
        if len(size) != 2 or min(size) < 1:
            raise ValueError(f"size must be (height, width) of positive integers, got {size!r}")
        if not max_depth > 0:
            raise ValueError(f"max_depth must be positive, got {max_depth!r}")
        if augment not in ("none", "random", "expand"):
            raise ValueError(f"augment must be none, random or expand, got {augment!r}")
        if inputs == "gray+seg":
            self.source.require_segmentation()
        self.inputs, self.target, self.truth = inputs, target, truth
        self.size: tuple[int, int] = (int(size[0]), int(size[1]))
        self.augment, self.seed, self.max_depth = augment, seed, max_depth
        self.epoch = 0
        self.skipped: list[str] = []
        self.names: list[str] = []
        for name in self.source.names(split):
            missing = [p for p in self._paths(name).values() if not p.is_file()]
            if not missing:
                self.names.append(name)
            elif skip_bad:
                self.skipped.append(name)
            else:
                hint = "run 'spdnnc data targets DIR'" if "disp_" in str(missing[0]) else None
                raise DataError("file not found", Location(str(missing[0])), hint=hint)

    @property
    def channels(self) -> int:
        """Input channels: 1 (gray) or 2 (gray + segmentation)."""
        return 2 if self.inputs == "gray+seg" else 1

    def set_epoch(self, epoch: int) -> None:
        """Select the epoch's random flips (``augment="random"``)."""
        self.epoch = epoch

    def _paths(self, name: str) -> dict[str, Path]:
        """Files sample ``name`` needs for the chosen inputs, target and truth."""
        paths = {"image": self.source.samples[name].left}
        if self.inputs == "gray+seg":
            paths["seg"] = self.source.segmentation_path(name)
        paths["target"] = self.source.map_path(name, self.target)
        paths["truth"] = self.source.map_path(name, self.truth)
        paths["calib"] = self.source.calib_path(name)
        return paths

    def __len__(self) -> int:
        return len(self.names) * (4 if self.augment == "expand" else 1)

    def _flip(self, index: int) -> tuple[bool, bool]:
        """(horizontal, vertical) flips of item ``index``."""
        if self.augment == "expand":
            return _FLIPS[index // len(self.names)]
        if self.augment == "random":
            rng = np.random.Generator(np.random.PCG64([self.seed, self.epoch, index]))
            h, v = rng.random(2) < 0.5
            return bool(h), bool(v)
        return False, False

    def _depth(self, name: str, key: str) -> np.ndarray:
        """Metric depth of map ``key`` (a target or truth) at ``self.size``, 0 = invalid."""
        depth = self.source.depth(name, key)
        return resize_depth(depth, self.size, self.source.maps[key].sparse)

    def __getitem__(self, index: int) -> dict[str, Any]:
        if not 0 <= index < len(self):
            raise IndexError(index)
        name = self.names[index % len(self.names)]
        paths = self._paths(name)
        h, w = self.size
        gray = read_gray(paths["image"])
        channels = [cv2.resize(gray, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32) / 255]
        if self.inputs == "gray+seg":
            labels = read_labels(paths["seg"])
            small = cv2.resize(labels, (w, h), interpolation=cv2.INTER_NEAREST)
            channels.append(small.astype(np.float32) / (NUM_CLASSES - 1))
        image = np.stack(channels)  # (C,H,W)
        target_depth = self._depth(name, self.target)
        truth = self._depth(name, self.truth)
        target_valid = target_depth > 0
        target = np.where(target_valid, normalise_depth(target_depth, self.max_depth), 0.0)
        maps = [image, target[None], target_valid[None], truth[None], (truth > 0)[None]]
        hflip, vflip = self._flip(index)
        if hflip:
            maps = [m[..., ::-1] for m in maps]
        if vflip:
            maps = [m[..., ::-1, :] for m in maps]
        image_t, target_t, tvalid_t, truth_t, valid_t = (
            torch.from_numpy(np.ascontiguousarray(m)) for m in maps
        )
        return {
            "input": image_t.float(),
            "target": target_t.float(),
            "target_valid": tvalid_t,
            "depth": truth_t.float(),
            "valid": valid_t,
            "name": name,
            "flip": (hflip, vflip),
        }
