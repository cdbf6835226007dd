"""The paper's pipeline for a gray + segmentation model: segmenter, then depth.

A gray+seg model given no ``--seg`` takes its class-id map from the shipped segmenter
(:data:`..model.shipped.SEGMENTER`): the segmenter sees the image by the same input rule, its
per-class logits' argmax is brought back to the image's size (nearest neighbour), and that map
is the depth model's second channel. ``--seg DIR`` names a folder of maps matched to the images
by name (``DIR/NAME.png`` for image ``NAME.jpg``, as ``data synth`` writes ``semantic/``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ...errors import DataError, ModelError
from ..data.inputs import model_input
from ..model.load import Loaded
from ..model.shipped import SEGMENTER, shipped_path
from .engines.base import Engine
from .sources import Source


@dataclass
class Segmenter:
    """A segmentation network and its engine: gray (H,W) in [0, 1] -> class ids (H,W) uint8."""

    engine: Engine
    size: tuple[int, int]  # (H, W) of its input
    name: str = SEGMENTER

    def __call__(self, gray: np.ndarray) -> np.ndarray:
        logits = self.engine(model_input(gray, None, self.size)[None])  # (1,K,h,w)
        ids = np.argmax(logits[0], axis=0).astype(np.uint8)
        height, width = gray.shape
        return cv2.resize(ids, (width, height), interpolation=cv2.INTER_NEAREST)


def shipped_segmenter_path() -> Path:
    """The shipped segmenter's checkpoint; a ModelError saying how to do without one."""
    path = shipped_path(SEGMENTER)
    if path is None:
        raise ModelError(
            f"this model takes gray + segmentation and no segmenter ({SEGMENTER}) is shipped",
            hint="give --seg MAP per image or --seg DIR (a folder of NAME.png class-id maps)",
        )
    return path


def check_segmenter(loaded: Loaded) -> None:
    """A ModelError unless ``loaded`` is a gray-only network with one output per class."""
    if loaded.channels != 1 or loaded.checkpoint is None:
        raise ModelError(f"{SEGMENTER} is not a trained gray-input segmenter")
    if loaded.checkpoint.config.task.value != "segmentation":
        raise ModelError(f"{SEGMENTER} was not trained for segmentation")


def maps_by_name(segs: Sequence[str], images: Sequence[Source]) -> list[str]:
    """``--seg`` as one map per image: a single folder gives ``DIR/NAME.png`` for each image
    (each must exist); files are kept as given."""
    if len(segs) != 1 or not Path(segs[0]).is_dir():
        return list(segs)
    folder = Path(segs[0])
    maps = []
    for source in images:
        path = folder / f"{source.name}.png"
        if not path.is_file():
            raise DataError(
                f"no segmentation map {path} for {source.path}",
                hint="--seg DIR holds one class-id map NAME.png per image NAME.*",
            )
        maps.append(str(path))
    return maps
