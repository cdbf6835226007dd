"""Does the model see geometry or brightness? Two measures.

- :func:`photometric_invariance`: the test split evaluated as it is and with its gray input
  brightened, darkened and gamma-changed (brightness x0.6 and x1.4, gamma 0.7 and 1.4, clipped
  to [0, 1]); a model that reads depth from geometry keeps its PSNR (the goal: each within
  0.5 dB of the unchanged set). ``spdnnc eval --photometric``.
- :func:`brightness_shortcut`: on any photos, the Pearson and the partial correlation (given
  the image row) of the predicted depth with the image's brightness; a model that learned
  "bright = far" shows a high partial correlation even where the row explains nothing.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import skimage.data
import torch
from skimage.color import rgb2gray

from ..data.camera import MAX_DEPTH
from ..data.dataset import DepthDataset
from ..data.stats import depth_brightness_correlation
from ..model.load import load_for_inference
from .metrics import MetricAccumulator, batch_metrics

Variant = Callable[[torch.Tensor], torch.Tensor]
VARIANTS: dict[str, Variant] = {
    "as is": lambda g: g,
    "brightness x0.6": lambda g: (g * 0.6).clamp(0, 1),
    "brightness x1.4": lambda g: (g * 1.4).clamp(0, 1),
    "gamma 0.7": lambda g: g.clamp(0, 1) ** 0.7,
    "gamma 1.4": lambda g: g.clamp(0, 1) ** 1.4,
}


def photometric_invariance(
    model: torch.nn.Module,
    data: str,
    inputs: str,
    size: tuple[int, int],
    split: str = "test",
    batch_size: int = 16,
) -> dict[str, dict[str, float | None]]:
    """Mean test metrics per variant of the gray input (exact truth); ``as is`` first."""
    dataset = DepthDataset(data, split, inputs, "post", size)  # type: ignore[arg-type]
    accumulators = {name: MetricAccumulator() for name in VARIANTS}
    model.eval()
    for start in range(0, len(dataset), batch_size):
        batch = dataset.batch(range(start, min(start + batch_size, len(dataset))))
        x, gt = batch["input"], batch["depth"]
        for name, change in VARIANTS.items():
            varied = x.clone()
            varied[:, :1] = change(x[:, :1])  # the gray channel only, never the class ids
            with torch.inference_mode():
                pred = model(varied).float().clamp(0, 1) * MAX_DEPTH
            for row in batch_metrics(pred, gt, names=batch["name"]):
                accumulators[name].add(row)
    return {name: acc.mean() for name, acc in accumulators.items()}


def checkpoint_invariance(
    checkpoint: str, data: str, model_file: str | None, split: str = "test"
) -> tuple[dict[str, float | None], dict[str, dict[str, float | None]]]:
    """:func:`photometric_invariance` of a checkpoint: PSNR per variant, and every metric."""
    loaded = load_for_inference([checkpoint], model_file)
    results = photometric_invariance(loaded.model, data, loaded.inputs.value, loaded.size, split)
    return {name: metrics["psnr"] for name, metrics in results.items()}, results


def invariance_lines(results: dict[str, dict[str, float | None]]) -> list[str]:
    """One line per variant: PSNR and its change against the unchanged input."""
    base = results["as is"]["psnr"] or 0.0
    lines = []
    for name, metrics in results.items():
        psnr = metrics["psnr"] or 0.0
        change = "" if name == "as is" else f"  ({psnr - base:+.2f} dB)"
        lines.append(f"{name:16s} PSNR {psnr:6.2f} dB{change}")
    return lines


def brightness_shortcut(
    predict: Callable[[np.ndarray], np.ndarray], photos: Sequence[tuple[str, np.ndarray]]
) -> dict[str, tuple[float, float]]:
    """Per photo: (Pearson, partial given the row) of predicted depth and brightness.

    ``predict`` maps a gray (H,W) image in [0, 1] to depth (H,W) at the same size.
    """
    out = {}
    for name, gray in photos:
        depth = predict(gray)
        valid = np.ones(gray.shape, dtype=bool)
        out[name] = depth_brightness_correlation(depth, gray, valid)
    return out


OUTDOOR = ("camera", "rocket")  # scikit-image's outdoor scenes (sky, ground, buildings)
INDOOR = ("coffee", "chelsea", "astronaut")


def sample_photos(names: Sequence[str] = OUTDOOR + INDOOR) -> list[tuple[str, np.ndarray]]:
    """Photos scikit-image ships (no download), gray in [0, 1]."""
    photos = []
    for name in names:
        image = getattr(skimage.data, name)()
        gray = rgb2gray(image) if image.ndim == 3 else image / 255.0
        photos.append((name, np.asarray(gray, dtype=np.float32)))
    return photos


def shortcut_lines(results: dict[str, tuple[float, float]]) -> list[str]:
    """One line per photo."""
    return [
        f"{name:10s} Pearson {p:+.2f}  partial given row {q:+.2f}"
        for name, (p, q) in results.items()
    ]
