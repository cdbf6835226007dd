"""One training sample as numpy arrays at the model's size: the rule the Dataset and the cache
share, so that a cached sample is bit-identical to one read from the PNGs.

:func:`load_sample` gives, for ``SampleSpec`` (inputs, target, truth, size, max_depth):

- ``input``  (C,H,W) float32 in [0,1] (:func:`inputs.model_input`);
- ``target`` (1,H,W) float32: clip(z / max_depth, 0, 1), 0 where ``target_valid`` is False;
- ``target_valid`` (1,H,W) bool;
- ``depth`` (1,H,W) float32 metres (the truth), 0 = invalid; ``valid`` (1,H,W) bool = depth > 0.

Depth maps are resized with nearest neighbour (never a depth that blends a car into the
building behind it), sparse ones (lidar) with a masked area average.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .camera import MAX_DEPTH, normalise_depth
from .inputs import Inputs, model_input, read_gray_unit
from .io import read_labels
from .sources import DataSource

KEYS = ("input", "target", "target_valid", "depth", "valid")  # the array fields of a sample


@dataclass(frozen=True)
class SampleSpec:
    """What a sample is made of: the options that change its arrays (and the cache key)."""

    inputs: Inputs = Inputs.GRAY
    target: str = "post"
    truth: str = "exact"
    size: tuple[int, int] = (80, 264)
    max_depth: float = MAX_DEPTH

    @property
    def channels(self) -> int:
        """Input channels (1 or 2)."""
        return Inputs(self.inputs).channels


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


def sample_paths(source: DataSource, name: str, spec: SampleSpec) -> dict[str, Path]:
    """The files sample ``name`` is made of, for the chosen inputs, target and truth."""
    paths = {"image": source.samples[name].left}
    if spec.inputs == Inputs.GRAY_SEG:
        paths["seg"] = source.segmentation_path(name)
    paths["target"] = source.map_path(name, spec.target)
    paths["truth"] = source.map_path(name, spec.truth)
    paths["calib"] = source.calib_path(name)
    return paths


def _depth(source: DataSource, name: str, key: str, size: tuple[int, int]) -> np.ndarray:
    """Metric depth (H,W) of map ``key`` (a target or truth) at ``size``, 0 = invalid."""
    return resize_depth(source.depth(name, key), size, source.maps[key].sparse)


def load_sample(source: DataSource, name: str, spec: SampleSpec) -> dict[str, np.ndarray]:
    """The arrays of sample ``name`` (see the module docstring), read from its files."""
    paths = sample_paths(source, name, spec)
    gray = read_gray_unit(paths["image"], photo_only=True)
    labels = read_labels(paths["seg"]) if "seg" in paths else None
    image = model_input(gray, labels, spec.size)  # (C,H,W)
    target_depth = _depth(source, name, spec.target, spec.size)
    truth = _depth(source, name, spec.truth, spec.size).astype(np.float32, copy=False)
    target_valid = target_depth > 0
    target = np.where(target_valid, normalise_depth(target_depth, spec.max_depth), 0.0)
    return {
        "input": image,
        "target": target.astype(np.float32)[None],
        "target_valid": target_valid[None],
        "depth": truth[None],
        "valid": (truth > 0)[None],
    }
