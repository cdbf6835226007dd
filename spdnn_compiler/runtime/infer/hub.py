"""The Python loader: a shipped model's name (or a checkpoint) to an ``nn.Module``, and depth in
metres for one image, as ``timm.create_model(name, pretrained=True)`` does for classifiers.

    import spdnn_compiler
    model = spdnn_compiler.load("paper-gray")          # nn.Module, eval mode, trained weights
    depth = spdnn_compiler.predict(model, "photo.jpg") # (H, W) float32 metres

:func:`predict` runs the rules of ``spdnnc predict`` (the one input rule, ``--fit``, upsampling
to the image's size) through the torch engine on the CPU; the engine is built once per model.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from torch import nn

from ...errors import DataError, ModelError
from ..data.camera import MAX_DEPTH
from ..data.inputs import to_unit
from ..data.io import read_labels
from .engines.factory import make_engine
from .predict import PredictOptions, Predictor, read_image
from .session import load as load_model

_PREDICTORS: weakref.WeakKeyDictionary[nn.Module, Predictor] = weakref.WeakKeyDictionary()


@dataclass(frozen=True)
class InputSpec:
    """What a loaded model takes: ``channels`` x ``height`` x ``width`` in [0, 1] (gray, or gray
    and the class-id map / (classes - 1)), and the metres its output 1.0 stands for."""

    channels: int
    height: int
    width: int
    inputs: str  # "gray" or "gray+seg"
    max_depth: float = MAX_DEPTH


def load(model: str | Path) -> nn.Module:
    """A shipped model by name (``spdnnc weights`` lists them) or a checkpoint (``RUN/best.pt``)
    as an ``nn.Module`` in eval mode with its trained weights; ``model.input_spec`` is its
    :class:`InputSpec`. A ModelError names an unknown model or a damaged file."""
    loaded = load_model([str(model)], None, random_weights=False)
    net = loaded.model.eval()
    spec = InputSpec(loaded.channels, *loaded.size, loaded.inputs.value)
    net.input_spec = spec  # type: ignore[assignment]  # a plain attribute of the module
    _PREDICTORS.pop(net, None)
    return net


def gray_of(image: Any) -> np.ndarray:
    """A path, a PIL image or an array (H,W gray, or H,W,3 / H,W,4 RGB(A); uint8, uint16 or
    float in [0, 1]) as float32 gray in [0, 1] (H,W)."""
    if isinstance(image, (str, Path)):
        return read_image(Path(image))
    array = np.asarray(image)  # a PIL image too (uint8 or uint16 pixels)
    if array.dtype.kind == "f":  # cvtColor takes float32 only, never float64
        array = array.astype(np.float32)
    if array.ndim == 3 and array.shape[2] in (3, 4):
        code = cv2.COLOR_RGBA2GRAY if array.shape[2] == 4 else cv2.COLOR_RGB2GRAY
        array = cv2.cvtColor(np.ascontiguousarray(array), code)
    if array.ndim != 2 or min(array.shape) < 1:
        raise DataError(f"an image must be (H,W) gray or (H,W,3) RGB, not {array.shape}")
    try:
        return to_unit(array)
    except ValueError as exc:
        raise DataError(str(exc)) from None


def _predictor(model: nn.Module, upsample: str, fit: str) -> Predictor:
    spec = getattr(model, "input_spec", None)
    if not isinstance(spec, InputSpec):
        raise ModelError(
            "this module has no input_spec", hint="load it with spdnn_compiler.load(NAME or PATH)"
        )
    options = PredictOptions(upsample=upsample, fit=fit, colour=False)
    cached = _PREDICTORS.get(model)
    if cached is not None and cached.options == options:
        return cached
    engine = cached.engine if cached is not None else None
    if engine is None:
        engine = make_engine(model, spec.channels, (spec.height, spec.width), "torch")
    predictor = Predictor(engine, (spec.height, spec.width), spec.channels, options)
    _PREDICTORS[model] = predictor
    return predictor


def predict(
    model: nn.Module,
    image: Any,
    seg: Any = None,
    *,
    upsample: str = "bilateral",
    fit: str = "stretch",
) -> np.ndarray:
    """Depth in metres, (H,W) float32 at the image's own size, for one image (see
    :func:`gray_of`); ``seg``: the class-id map (a path or an (H,W) integer array) for a
    gray+seg model. ``upsample`` and ``fit`` are ``spdnnc predict``'s options."""
    predictor = _predictor(model, upsample, fit)
    labels = None
    if seg is not None:
        labels = read_labels(Path(seg)) if isinstance(seg, (str, Path)) else np.asarray(seg)
    if (labels is None) != (predictor.channels == 1):
        need = "a segmentation map (seg=)" if predictor.channels == 2 else "no seg="
        raise DataError(f"this model takes {predictor.channels} channel(s): give {need}")
    name = str(image) if isinstance(image, (str, Path)) else "the image"
    return predictor.depth(gray_of(image), labels, name)


__all__ = ["InputSpec", "gray_of", "load", "predict"]
