"""``spdnnc predict``: depth for any image (or video frame), at the image's own size.

The image (8- or 16-bit, gray or colour, any size) becomes the model's input by the one rule of
:func:`..data.inputs.model_input`, after ``--fit``: ``stretch`` (the whole image, aspect ratio
not kept), ``crop`` (the centre crop of the model's aspect ratio; the depth map covers the crop)
or ``pad`` (edge-replicated to the model's aspect ratio; the padding is cut off the output). The
predicted depth is brought back to the image's size by joint bilateral upsampling guided by the
image (diameter capped at :data:`MAX_DIAMETER`, so time grows linearly with the image), or
``bilinear``. Per image ``<name>_depth.png`` (16-bit, metres x 256, the KITTI encoding) and
``<name>_color.png`` (:mod:`.colour`) are written; ``spdnnc eval --pred`` reads the depth files
as they are (``<name>_depth.png`` is matched to the ground truth ``<name>.png``). ``--format npy``
writes ``<name>_depth.npy`` instead (float32 metres, full precision), ``both`` writes both.

A gray + segmentation model's map must be the image's size and hold only the model's class ids
(0 to ``NUM_CLASSES - 1``): another map would silently change the depth.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ...errors import DataError, Location
from ...fileio import write_atomic
from ..allocator import tune_allocator
from ..data.camera import MAX_DEPTH
from ..data.classes import NUM_CLASSES
from ..data.colour import BAR_WIDTH, colour_map
from ..data.inputs import MAX_UPSCALE, read_gray_unit, upscale_factor
from ..data.inputs import model_input as _model_input
from ..data.io import check_pixels, read_labels, write_png, write_png16
from .engines.base import Engine, finite
from .options import DepthFormat, Fit, Upsample

__all__ = ["BAR_WIDTH", "Predictor", "PredictOptions", "colour_map", "read_image", "upsample"]
FITS = tuple(f.value for f in Fit)
UPSAMPLES = tuple(u.value for u in Upsample)
MAX_DIAMETER = 9  # pixels of the joint bilateral filter, whatever the upsampling factor
ASPECT_TOLERANCE = 0.10  # warn when the image's aspect ratio differs from the model's by more
DEPTH_SUFFIX, COLOUR_SUFFIX, NPY_SUFFIX = "_depth.png", "_color.png", "_depth.npy"
FORMATS = tuple(f.value for f in DepthFormat)
OWN_SUFFIXES = (DEPTH_SUFFIX, COLOUR_SUFFIX, NPY_SUFFIX, "_depth.mp4")  # what predict writes


def is_own_output(path: Path) -> bool:
    """Whether ``path`` is named as a file predict writes (never read back as an input)."""
    return path.name.lower().endswith(OWN_SUFFIXES)


def check_labels(labels: np.ndarray, shape: tuple[int, ...], name: str) -> None:
    """DataError unless ``labels`` is ``shape`` and holds only the model's class ids."""
    if labels.shape != shape:
        raise DataError(
            f"the segmentation map is {labels.shape[1]}x{labels.shape[0]}, the image "
            f"{shape[1]}x{shape[0]}: a map must be the image's size",
            Location(name),
        )
    top = int(labels.max()) if labels.size else 0
    if top >= NUM_CLASSES:
        count = int(np.count_nonzero(labels >= NUM_CLASSES))
        raise DataError(
            f"the segmentation map holds class id {top} ({count:,} pixels), outside the "
            f"model's {NUM_CLASSES} classes (0-{NUM_CLASSES - 1})",
            Location(name),
            hint="give the class-id maps of spdnnc data synth (semantic/NAME.png) or of the "
            "segmenter; 255 'void' pixels must be mapped to a class first",
        )


def read_image(path: Path) -> np.ndarray:
    """Any 8- or 16-bit image as float32 gray in [0, 1] (H,W) (the data wing's one reader)."""
    return read_gray_unit(Path(path))


def model_input(gray: np.ndarray, labels: np.ndarray | None, size: tuple[int, int]) -> Any:
    """The data wing's one input rule as a torch tensor (1,C,H,W) (for callers that want one)."""
    import torch  # late: predict on ONNX Runtime or OpenVINO never loads torch (~4.6 s)

    return torch.from_numpy(_model_input(gray, labels, size)[None])


def diameter(scale: float) -> int:
    """The bilateral filter's diameter for an upsampling factor: 2·scale + 1, capped."""
    return int(min(2 * round(scale) + 1, MAX_DIAMETER))


def upsample(depth: np.ndarray, guide: np.ndarray, method: str) -> np.ndarray:
    """Depth (h,w) brought to the guide image's (H,W): bilinear, or joint bilateral."""
    height, width = guide.shape
    up = cv2.resize(depth, (width, height), interpolation=cv2.INTER_LINEAR)
    if method == "bilinear" or up.shape == depth.shape:
        return up
    # Edges of the depth follow the image's edges: filter the bilinear depth with range weights
    # from the full-resolution image (Kopf et al.'s joint bilateral upsampling, one pass).
    scale = max(height / depth.shape[0], width / depth.shape[1])
    d = diameter(scale)
    return cv2.ximgproc.jointBilateralFilter(
        guide.astype(np.float32), up.astype(np.float32), d, 0.1, min(max(scale, 1.0), d / 2)
    )


@dataclass(frozen=True)
class Geometry:
    """Where the model's input came from: the image region and the padding added to it."""

    region: tuple[int, int, int, int]  # y0, y1, x0, x1 of the image that was used
    pad: tuple[int, int, int, int] = (0, 0, 0, 0)  # top, bottom, left, right (pixels)


def fit_image(
    gray: np.ndarray, size: tuple[int, int], fit: str, name: str = "the image"
) -> tuple[np.ndarray, Geometry]:
    """The image as the model will see it (before resizing), per ``--fit``; DataError naming
    ``name`` when the padding would pass the pixel cap (checked before it is allocated)."""
    height, width = gray.shape
    target = size[1] / size[0]  # the model's width / height
    if fit == "stretch":
        return gray, Geometry((0, height, 0, width))
    if fit == "crop":
        if width / height > target:  # too wide: keep the centre columns
            w = max(1, round(height * target))
            x0 = (width - w) // 2
            return gray[:, x0 : x0 + w], Geometry((0, height, x0, x0 + w))
        h = max(1, round(width / target))
        y0 = (height - h) // 2
        return gray[y0 : y0 + h], Geometry((y0, y0 + h, 0, width))
    if width / height > target:  # too wide: pad rows
        extra = max(0, round(width / target) - height)
        pad = (extra // 2, extra - extra // 2, 0, 0)
    else:
        extra = max(0, round(height * target) - width)
        pad = (0, 0, extra // 2, extra - extra // 2)
    padded_shape = (height + pad[0] + pad[1], width + pad[2] + pad[3])
    check_pixels(padded_shape, name, "--fit pad would make", "use --fit crop or --fit stretch")
    padded = cv2.copyMakeBorder(gray, *pad, cv2.BORDER_REPLICATE)
    return padded, Geometry((0, height, 0, width), pad)


def unpad(pred: np.ndarray, geometry: Geometry, padded: tuple[int, int]) -> np.ndarray:
    """Cut the padding off a model-size prediction (h,w), in the model's coordinates."""
    top, bottom, left, right = geometry.pad
    if not any(geometry.pad):
        return pred
    h, w = pred.shape
    sy, sx = h / padded[0], w / padded[1]
    y0, y1 = round(top * sy), h - round(bottom * sy)
    x0, x1 = round(left * sx), w - round(right * sx)
    return pred[y0 : max(y1, y0 + 1), x0 : max(x1, x0 + 1)]


def aspect_differs(shape: tuple[int, int], size: tuple[int, int]) -> bool:
    """True when the image's aspect ratio differs from the model's by more than 10 %."""
    ratio = (shape[1] / shape[0]) / (size[1] / size[0])
    return bool(abs(ratio - 1.0) > ASPECT_TOLERANCE)


@dataclass(frozen=True)
class PredictOptions:
    """How predictions are made and drawn."""

    upsample: str = "bilateral"
    fit: str = "stretch"
    cmap: str = "jet"
    range: str = "fixed"
    colour: bool = True
    format: str = "png16"  # png16 | npy | both (FORMATS)
    strict: bool = False  # undecodable video frames are an error, not a warning

    def names(self, base: Path) -> list[Path]:
        """The files written for one image at ``base`` (in the order :meth:`Predictor.write`
        writes them)."""
        suffixes = [DEPTH_SUFFIX] if self.format != "npy" else []
        suffixes += [NPY_SUFFIX] if self.format != "png16" else []
        suffixes += [COLOUR_SUFFIX] if self.colour else []
        return [base.with_name(base.name + suffix) for suffix in suffixes]


@dataclass
class Predictor:
    """An engine and the rules that turn images into depth maps and files."""

    engine: Engine
    size: tuple[int, int]  # (H, W) of the model's input
    channels: int
    options: PredictOptions = field(default_factory=PredictOptions)
    stretched: list[str] = field(default_factory=list)  # names squashed by --fit stretch
    upscaled: list[str] = field(default_factory=list)  # names enlarged more than MAX_UPSCALE
    # A gray+seg model's class-id map when none is given: gray (H,W) -> ids (H,W) (.segment)
    segmenter: Callable[[np.ndarray], np.ndarray] | None = None

    def __post_init__(self) -> None:
        tune_allocator()
        self.buffer = np.zeros((1, self.channels, *self.size), np.float32)  # (1,C,H,W)
        for _ in range(2):  # warm-up: allocator, kernels, the engine's own buffers
            self.engine(self.buffer)

    def prepare(
        self, gray: np.ndarray, labels: np.ndarray | None, name: str
    ) -> tuple[np.ndarray, Geometry, tuple[int, int]]:
        """The model input (1,C,H,W) of one image, its geometry and the fitted image's shape."""
        if self.options.fit == "stretch" and aspect_differs(gray.shape, self.size):
            self.stretched.append(name)
        if labels is None and self.channels == 2 and self.segmenter is not None:
            labels = self.segmenter(gray)
        fitted, geometry = fit_image(gray, self.size, self.options.fit, name)
        if upscale_factor(fitted.shape, self.size) > MAX_UPSCALE:
            self.upscaled.append(name)
        if labels is not None:
            check_labels(labels, gray.shape, name)
            labels, _ = fit_image(labels, self.size, self.options.fit)
        x = _model_input(fitted, labels, self.size)[None]  # (1,C,H,W)
        return x, geometry, (fitted.shape[0], fitted.shape[1])

    def finish(
        self, out: np.ndarray, gray: np.ndarray, geometry: Geometry, fitted: tuple[int, int]
    ) -> np.ndarray:
        """Metric depth (H,W) at the used region's size from the model output (1,1,h,w)."""
        pred = unpad(np.clip(out[0, 0], 0.0, 1.0), geometry, fitted)
        y0, y1, x0, x1 = geometry.region
        depth = upsample(pred * np.float32(MAX_DEPTH), gray[y0:y1, x0:x1], self.options.upsample)
        return np.clip(depth, 1.0 / 256, MAX_DEPTH)  # a prediction is never "invalid" (0)

    def depth(self, gray: np.ndarray, labels: np.ndarray | None, name: str) -> np.ndarray:
        """Metric depth for one gray image (H,W) in [0, 1]."""
        x, geometry, fitted = self.prepare(gray, labels, name)
        self.buffer[...] = x  # one input buffer, reused
        out = finite(self.engine(self.buffer), name)
        return self.finish(out, gray, geometry, fitted)

    def write(self, depth: np.ndarray, base: Path) -> list[Path]:
        """``<base>_depth.png`` (16-bit) and/or ``<base>_depth.npy`` (float32 metres, per
        ``format``) and, with colour, ``<base>_color.png``; each written atomically."""
        paths = self.options.names(base)
        for path in paths:
            if path.name.endswith(DEPTH_SUFFIX):
                write_png16(path, depth)
            elif path.name.endswith(NPY_SUFFIX):
                buffer = io.BytesIO()
                np.save(buffer, depth.astype(np.float32), allow_pickle=False)
                write_atomic(path, buffer.getvalue())
            else:
                write_png(path, self.coloured(depth))
        return paths

    def coloured(self, depth: np.ndarray) -> np.ndarray:
        """The colour map of a depth map, with its bar (RGB)."""
        return colour_map(depth, MAX_DEPTH, self.options.cmap, self.options.range)


def predict_image(predictor: Predictor, image: Path, seg: Path | None, base: Path) -> list[Path]:
    """Predict one image file and write its files at ``base`` (see :meth:`Predictor.write`)."""
    gray = read_image(image)
    labels = read_labels(seg) if seg is not None else None
    return predictor.write(predictor.depth(gray, labels, str(image)), base)
