"""The PyTorch ``Dataset`` for training and evaluation on a synth or KITTI stereo folder.

The folder's layout, split, maps and calibration come from :func:`sources.open_source`: on a
real KITTI folder the ground truth ("exact" and "lidar" alike) is the sparse ``disp_occ_0``
converted to depth with each frame's calibration, and the split is a seeded 70/20/10 one.

Each item is a dict of tensors at ``size`` (default 80x264, the paper's input size):

- ``input``  (C,H,W) float32 in [0,1]: :func:`inputs.model_input` of the left image (the one
  rule ``spdnnc predict`` uses too: gray / 255, then area averaged); with
  ``inputs="gray+seg"`` a second channel = class id / (NUM_CLASSES - 1) (classes.py).
- ``target`` (1,H,W) float32: the chosen target's depth normalised as clip(z / 80 m, 0, 1)
  (docs/data.md, "Target normalisation"); 0 where ``target_valid`` is False;
  :func:`denormalise_depth` inverts it.
- ``target_valid`` (1,H,W) bool: pixels the target covers (raw has holes, lidar is sparse).
- ``depth`` (1,H,W) float32: the ground truth for metrics in metres (exact or lidar), 0 = invalid;
  ``valid`` (1,H,W) bool is ``depth > 0``.
- ``name`` (str) and ``flip`` (tuple[bool, bool]: horizontal, vertical).

Resizing: images with area averaging, labels and dense depth maps with nearest neighbour (never
a depth that blends a car into the building behind it); sparse lidar depth with a masked area
average (every low-resolution pixel that held a return keeps one). See :mod:`samples`.

With ``cache=True`` the split is preprocessed once into memory-mapped arrays (:mod:`cache`)
and items are read from them; augmentation (:mod:`augment`) runs on the arrays either way, so
cached and uncached items are equal. :meth:`DepthDataset.batch` gives whole batches at once
(the trainer's fast path, no DataLoader needed) and :meth:`DepthDataset.arrays` the split's
memory maps.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from torch.utils.data import Dataset

from ...errors import DataError, Location
from .augment import augment_batch, expanded, flips
from .cache import open_cache
from .camera import MAX_DEPTH
from .inputs import Augment, AugmentName, Inputs, InputsName
from .samples import KEYS, SampleSpec, load_sample, resize_depth, sample_paths
from .sources import open_source

__all__ = ["Augment", "DepthDataset", "Inputs", "Target", "Truth", "resize_depth"]

Target = Literal["raw", "post", "exact", "lidar"]
Truth = Literal["exact", "lidar"]

_TARGETS = ("raw", "post", "exact", "lidar")


def _check(target: str, truth: str, size: tuple[int, int], max_depth: float) -> None:
    """ValueError for an unknown target or truth, a bad size or max_depth."""
    if target not in _TARGETS:
        raise ValueError(f"target must be one of {', '.join(_TARGETS)}, got {target!r}")
    if truth not in ("exact", "lidar"):
        raise ValueError(f"truth must be 'exact' or 'lidar', got {truth!r}")
    if len(size) != 2 or min(size) < 1:
        raise ValueError(f"size must be (height, width) of positive integers, got {size!r}")
    if not max_depth > 0:
        raise ValueError(f"max_depth must be positive, got {max_depth!r}")


class DepthDataset(Dataset[dict[str, Any]]):
    """Monocular depth samples of a synth or KITTI stereo folder (targets from ``data targets``).

    ``augment`` (:class:`Augment`, or its string): "none"; "random" (each flip with p = 0.5,
    drawn from (seed, epoch, index) so workers agree; call :meth:`set_epoch`); "expand" (the
    paper's fourfold set: every sample as is, flipped horizontally, vertically, and both);
    "photometric" (horizontal flip with p = 0.5 and gray-channel jitter, :mod:`augment`).

    Keyword-only: ``cache`` (build or reuse the split's memory-mapped arrays, :mod:`cache`),
    ``cache_dir`` (where; default ``<data>/.cache``, else the user cache folder), ``jobs``
    (worker processes building it; None = every CPU) and ``limit`` (keep the first ``limit``
    names of the split; the cache holds those only).
    """

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        inputs: Inputs | InputsName = "gray",
        target: Target = "post",
        size: tuple[int, int] = (80, 264),
        augment: Augment | AugmentName = "none",
        truth: Truth = "exact",
        seed: int = 0,
        skip_bad: bool = False,
        max_depth: float = MAX_DEPTH,
        *,
        cache: bool = False,
        cache_dir: str | Path | None = None,
        jobs: int | None = None,
        limit: int | None = None,
    ) -> None:
        self.source = open_source(Path(root))
        self.root = self.source.root
        self.inputs = Inputs.parse(inputs)
        _check(target, truth, size, max_depth)
        self.augment = Augment.parse(augment)
        if self.inputs == Inputs.GRAY_SEG:
            self.source.require_segmentation()
        self.target, self.truth = target, truth
        self.size: tuple[int, int] = (int(size[0]), int(size[1]))
        self.seed, self.max_depth = seed, max_depth
        self.spec = SampleSpec(self.inputs, target, truth, self.size, float(max_depth))
        self.split = split
        self.epoch = 0
        self.skipped: list[str] = []
        self.names: list[str] = []
        for name in self.source.names(split):
            missing = [p for p in sample_paths(self.source, name, self.spec).values()]
            missing = [p for p in missing if not p.is_file()]
            if not missing:
                self.names.append(name)
            elif skip_bad:
                self.skipped.append(name)
            else:
                hint = "run 'spdnnc data targets DIR'" if "disp_" in str(missing[0]) else None
                raise DataError("file not found", Location(str(missing[0])), hint=hint)
        if limit is not None:
            self.names = self.names[: max(limit, 0)]
        self.cache = None
        if cache:
            where = Path(cache_dir) if cache_dir is not None else None
            self.cache = open_cache(self.source, split, self.names, self.spec, where, jobs)

    @property
    def channels(self) -> int:
        """Input channels: 1 (gray) or 2 (gray + segmentation)."""
        return self.inputs.channels

    def set_epoch(self, epoch: int) -> None:
        """Select the epoch's random augmentation (``random``, ``photometric``)."""
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.names) * expanded(self.augment)

    def _flip(self, index: int) -> tuple[bool, bool]:
        """(horizontal, vertical) flips of item ``index`` in the current epoch."""
        return flips(self.augment, self.seed, self.epoch, index, len(self.names))

    def _check_indices(self, indices: Sequence[int]) -> list[int]:
        """``indices`` as ints; IndexError for one outside [0, len)."""
        out = [int(i) for i in indices]
        bad = next((i for i in out if not 0 <= i < len(self)), None)
        if bad is not None:
            raise IndexError(bad)
        return out

    def _arrays(self, indices: list[int]) -> dict[str, np.ndarray]:
        """The un-augmented arrays of items ``indices``, stacked: (B,C,H,W) and (B,1,H,W)."""
        names = [self.names[i % len(self.names)] for i in indices]
        if self.cache is not None:
            rows = np.array([self.cache.row[name] for name in names], dtype=np.int64)
            return self.cache.rows(rows)
        samples = [load_sample(self.source, name, self.spec) for name in names]
        if not samples:
            return {key: np.zeros((0, 1, *self.size), np.float32) for key in KEYS}
        return {key: np.stack([s[key] for s in samples]) for key in KEYS}

    def batch(self, indices: Sequence[int], epoch: int | None = None) -> dict[str, Any]:
        """Items ``indices`` as one batch, augmented for ``epoch`` (default: :meth:`set_epoch`'s).

        The same values as ``[self[i] for i in indices]`` collated, without per-item overhead:
        ``input`` (B,C,H,W) float32, ``target`` (B,1,H,W) float32, ``target_valid`` (B,1,H,W)
        bool, ``depth`` (B,1,H,W) float32, ``valid`` (B,1,H,W) bool, ``flip`` (B,2) bool
        (horizontal, vertical), ``index`` (B,) int64, ``name`` list[str].
        """
        items = self._check_indices(indices)
        arrays = self._arrays(items)
        when = self.epoch if epoch is None else epoch
        applied = augment_batch(arrays, items, self.augment, self.seed, when, len(self.names))
        out: dict[str, Any] = {k: torch.from_numpy(np.ascontiguousarray(arrays[k])) for k in KEYS}
        out["flip"] = torch.from_numpy(applied)
        out["index"] = torch.tensor(items, dtype=torch.int64)
        out["name"] = [self.names[i % len(self.names)] for i in items]
        return out

    def arrays(self) -> dict[str, np.ndarray]:
        """The cached split as read-only memory maps (un-augmented), rows in ``cache_names``.

        ``input`` (N,C,H,W) float32, ``target``/``depth`` (N,1,H,W) float32,
        ``target_valid``/``valid`` (N,1,H,W) bool. RuntimeError without ``cache=True``.
        """
        if self.cache is None:
            raise RuntimeError("DepthDataset.arrays() needs cache=True")
        return dict(self.cache.arrays)

    @property
    def cache_names(self) -> list[str]:
        """The sample names of the rows of :meth:`arrays` (the names the cache was built for)."""
        return list(self.cache.names) if self.cache is not None else list(self.names)

    def __getitem__(self, index: int) -> dict[str, Any]:
        if not 0 <= index < len(self):
            raise IndexError(index)
        batch = self.batch([index])
        item = {key: batch[key][0] for key in KEYS}
        hflip, vflip = (bool(f) for f in batch["flip"][0])
        return {**item, "name": batch["name"][0], "flip": (hflip, vflip)}
