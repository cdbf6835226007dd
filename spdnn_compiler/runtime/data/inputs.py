"""The model's input, one rule for training and prediction; the input and augmentation modes.

:func:`model_input` is the only place where an image becomes the network's input, so that
the Dataset (training, evaluation) and ``spdnnc predict`` give the same tensor for the same
file. The rule: the gray image is first converted to float32 in [0, 1] (uint8 / 255, uint16 /
65535; a float image is taken as it is), then resized to the model's size with area
averaging; the class ids (``gray+seg``) are resized with nearest neighbour and scaled to
[0, 1] as id / (NUM_CLASSES - 1). :func:`read_gray_unit` is the one reader (colour to gray
with OpenCV's BT.601 weights, 8 or 16 bits).

:class:`Inputs` and :class:`Augment` are str-valued enums: ``Inputs("gray+seg")`` parses a
command-line string, and each member compares equal to its string (``Inputs.GRAY == "gray"``),
so code and configs written with plain strings keep working.

Late imports: numpy and OpenCV (and :mod:`.io`, which imports them) inside the functions: the
enums are loaded on start-up (configs and command lines), and ``spdnnc --help`` must not pay
their ~0.4 s.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from ...errors import DataError, Location
from .classes import NUM_CLASSES

if TYPE_CHECKING:
    import numpy as np

InputsName = Literal["gray", "gray+seg"]
MAX_UPSCALE = 4.0  # an input enlarged more than this (in either direction) is warned about
AugmentName = Literal["none", "random", "expand", "photometric"]


class Inputs(StrEnum):
    """What the network sees: the gray image, or the gray image plus the class-id map."""

    GRAY = "gray"
    GRAY_SEG = "gray+seg"

    @property
    def channels(self) -> int:
        """Input channels: 1 (gray) or 2 (gray + segmentation)."""
        return 2 if self is Inputs.GRAY_SEG else 1

    @classmethod
    def parse(cls, value: str) -> Inputs:
        """The member named by ``value``; ValueError listing the choices otherwise."""
        try:
            return cls(value)
        except ValueError:
            raise ValueError(f"inputs must be 'gray' or 'gray+seg', got {value!r}") from None


class Augment(StrEnum):
    """Training augmentation (see :mod:`augment`).

    ``none``; ``random`` (each of the horizontal and vertical flips with p = 0.5);
    ``expand`` (the paper's fourfold set: each sample as is and flipped three ways);
    ``photometric`` (horizontal flip with p = 0.5 plus brightness, contrast, gamma, noise and
    blur jitter of the gray channel; never of the class ids nor of the targets).
    """

    NONE = "none"
    RANDOM = "random"
    EXPAND = "expand"
    PHOTOMETRIC = "photometric"

    @classmethod
    def parse(cls, value: str) -> Augment:
        """The member named by ``value``; ValueError listing the choices otherwise."""
        try:
            return cls(value)
        except ValueError:
            names = ", ".join(m.value for m in cls)
            raise ValueError(f"augment must be one of {names}, got {value!r}") from None


def to_unit(image: np.ndarray) -> np.ndarray:
    """A gray image as float32 in [0, 1]: uint8 / 255, uint16 / 65535, float clipped."""
    import numpy as np

    if image.dtype == np.uint8:
        return image.astype(np.float32) / np.float32(255.0)
    if image.dtype == np.uint16:
        return image.astype(np.float32) / np.float32(65535.0)
    if np.issubdtype(image.dtype, np.floating):
        return np.clip(image.astype(np.float32, copy=False), 0.0, 1.0)
    raise ValueError(f"unsupported image type {image.dtype} (expected 8- or 16-bit or float)")


def upscale_factor(shape: tuple[int, int], size: tuple[int, int]) -> float:
    """How much an image of ``shape`` (h, w) is enlarged to become an input of ``size`` (H, W):
    the larger of H/h and W/w (below 1: it is shrunk)."""
    return max(size[0] / shape[0], size[1] / shape[1])


def model_input(gray: np.ndarray, labels: np.ndarray | None, size: tuple[int, int]) -> np.ndarray:
    """The network's input (C,H,W) float32 in [0, 1] at ``size`` = (H, W).

    ``gray`` (h,w) uint8, uint16 or float in [0, 1]: converted by :func:`to_unit`, then area
    averaged. ``labels`` (h,w) uint8 class ids or None: nearest neighbour, / (NUM_CLASSES - 1).
    """
    import cv2
    import numpy as np

    if gray.ndim != 2:
        raise ValueError(f"model_input takes a gray (H,W) image, got shape {gray.shape}")
    h, w = size
    unit = to_unit(gray)
    channels = [unit if unit.shape == (h, w) else _area(unit, (h, w))]
    if labels is not None:
        small = cv2.resize(labels, (w, h), interpolation=cv2.INTER_NEAREST)
        channels.append(small.astype(np.float32) / np.float32(NUM_CLASSES - 1))
    return np.stack(channels)  # (C,H,W)


def _area(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Area-averaged resize of a float32 (h,w) image to (H,W), clipped back into [0, 1]."""
    import cv2
    import numpy as np

    h, w = size
    small = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
    return np.clip(small, 0.0, 1.0)  # (H,W); averaging never leaves [0,1] beyond rounding


def read_gray_unit(path: Path, photo_only: bool = False) -> np.ndarray:
    """Any 8- or 16-bit gray or colour image as float32 gray in [0, 1] (H,W); a float32 one (a
    Radiance ``.hdr``) is taken as it is, clipped to [0, 1] (:func:`to_unit`).

    Colour (BGR or BGRA) becomes gray with ``cv2.cvtColor``. ``photo_only``: a 16-bit
    single-channel file is refused (DataError) as a depth or disparity map, which is what such
    a file in a data folder's image folder is.
    """
    import cv2
    import numpy as np

    from .io import check_photo, read_checked

    image, mode = read_checked(Path(path), cv2.IMREAD_UNCHANGED)
    if photo_only:
        check_photo(mode, Path(path))
    if image.dtype not in (np.uint8, np.uint16, np.float32):
        raise DataError(
            f"unsupported image type {image.dtype} (expected 8- or 16-bit, or a float .hdr)",
            Location(str(path)),
        )
    if image.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        image = cv2.cvtColor(image, code)
    return to_unit(image)
