"""``spdnnc eval``: a checkpoint on a data split, or predicted depth PNGs against ground truth.

Metrics are those of :mod:`metrics` (docs/metrics.md): the paper's eight on clip(depth / 80 m,
0, 1) and the KITTI ones on metric depth, per image, then averaged over images.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from ...errors import DataError, Location
from ...fileio import write_atomic
from ..data.camera import MAX_DEPTH
from .metrics import MetricAccumulator, Metrics, batch_metrics, format_kitti_table, format_table

if TYPE_CHECKING:
    from .engines import Engine

TRUTHS = ("exact", "lidar", "stereo")
DEPTH_SUFFIX, COLOUR_SUFFIX = "_depth.png", "_color.png"  # what spdnnc predict writes


@dataclass
class Evaluation:
    """Mean metrics of one method over a set of images, and the per-image rows."""

    name: str
    metrics: Metrics
    images: int
    per_image: dict[str, Metrics] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> str:
        """The ``--json`` document: ``metrics`` has exactly the METRIC_KEYS."""
        body = {
            "name": self.name,
            "images": self.images,
            "metrics": self.metrics,
            **self.info,
            "per_image": self.per_image,
        }
        return json.dumps(body, indent=2, sort_keys=True, allow_nan=False) + "\n"

    def tables(self) -> str:
        """Table 2 (the paper's metrics) and Table 5 (KITTI metrics) layouts."""
        rows = {self.name: self.metrics}
        return f"{format_table(rows)}\n\n{format_kitti_table(rows)}\n"


def predict_batch(model: torch.nn.Module, x: torch.Tensor) -> torch.Tensor:
    """Metric depth (B,1,H,W) in metres from a model whose output is depth / 80 m."""
    with torch.inference_mode():
        return model(x).float().clamp(0, 1) * MAX_DEPTH


def engine_batch(engine: Engine, x: torch.Tensor) -> torch.Tensor:
    """Metric depth (B,1,H,W) in metres from an engine; a non-finite output refused."""
    from .engines import finite

    out = finite(engine(x.numpy()), "an evaluation batch")
    return torch.from_numpy(out).clamp(0, 1) * MAX_DEPTH


def runner(model: torch.nn.Module, engine: Engine | None) -> Callable[[torch.Tensor], torch.Tensor]:
    """Metric depth of an input batch, by the engine when given, else eager torch."""
    if engine is not None:
        return partial(engine_batch, engine)
    return partial(predict_batch, model)


def flip_averaged(run: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor) -> torch.Tensor:
    """The mean of ``run(x)`` and the mirrored ``run`` of the mirrored ``x`` (monodepth2's
    post-processing, without its border ramps): (B,C,H,W) -> (B,1,H,W)."""
    return 0.5 * (run(x) + run(x.flip(-1)).flip(-1))


def evaluate_model(
    model: torch.nn.Module,
    data: str,
    *,
    inputs: str,
    size: tuple[int, int],
    split: str = "test",
    truth: str = "exact",
    batch_size: int = 8,
    median_scaling: bool = False,
    name: str = "model",
    workers: int = 0,
    engine: Engine | None = None,
    flip_average: bool = False,
) -> Evaluation:
    """A model's metrics on a split of a data folder, at the model's input size.

    ``engine`` (:mod:`.engines`) runs the model when given; otherwise eager torch.
    ``flip_average``: each prediction averaged with that of the mirrored image (twice the cost).
    """
    from ..data.dataset import DepthDataset

    stereo = truth == "stereo"
    dataset = DepthDataset(data, split, inputs, "post", size, truth="exact" if stereo else truth)  # type: ignore[arg-type]
    if not dataset.names:
        raise DataError(
            f"the '{split}' split is empty",
            Location(data),
            hint="make more samples: spdnnc data synth --count N",
        )
    loader = torch.utils.data.DataLoader(dataset, batch_size=batch_size, num_workers=workers)
    acc, rows = MetricAccumulator(), {}
    model.eval()

    run = runner(model, engine)  # (B,C,H,W) -> metres (B,1,H,W)
    for batch in loader:
        x = batch["input"]  # (B,C,H,W)
        pred = flip_averaged(run, x) if flip_average else run(x)
        if stereo:  # the post-processed stereo target, in metres
            gt = torch.where(batch["target_valid"], batch["target"] * MAX_DEPTH, 0.0)
        else:
            gt = batch["depth"]
        for image, row in zip(
            batch["name"],
            batch_metrics(pred, gt, names=batch["name"], median_scaling=median_scaling),
            strict=True,
        ):
            acc.add(row)
            rows[image] = row
    info: dict[str, Any] = {
        "split": split,
        "truth": truth,
        "data": str(data),
        "median_scaling": median_scaling,
        "flip_average": flip_average,
    }
    if engine is not None:
        info["engine"] = engine.settings()
    return Evaluation(name, acc.mean(), acc.images, rows, info)


def prediction_key(name: str) -> str | None:
    """The ground-truth name a prediction file answers: ``a_depth.png`` and ``a.png`` -> ``a.png``;
    None for predict's colour maps (``a_color.png``)."""
    if name.endswith(COLOUR_SUFFIX):
        return None
    if name.endswith(DEPTH_SUFFIX):
        return name[: -len(DEPTH_SUFFIX)] + ".png"
    return name


def _depth_pngs(folder: Path, what: str, predictions: bool = False) -> dict[str, Path]:
    """The ``*.png`` files of a folder by (ground-truth) name."""
    if not folder.is_dir():
        raise DataError(f"{what} folder not found", Location(str(folder)))
    files: dict[str, Path] = {}
    for p in sorted(folder.glob("*.png")):
        key = prediction_key(p.name) if predictions else p.name
        if key is not None and p.is_file() and (key not in files or p.name == key):
            files[key] = p
    if not files:
        raise DataError(
            f"no PNG files in the {what} folder",
            Location(str(folder)),
            hint="depth maps are 16-bit PNGs of metres x 256 (0 = invalid)",
        )
    return files


def evaluate_folders(
    pred_dir: str, gt_dir: str, *, median_scaling: bool = False, name: str = "prediction"
) -> Evaluation:
    """16-bit depth PNGs (metres x 256, 0 = invalid) against ground truth, matched by name.

    A prediction ``a.png`` or ``a_depth.png`` (what ``spdnnc predict`` writes) answers the ground
    truth ``a.png``; ``a_color.png`` is skipped.
    """
    import cv2

    from ..data.io import read_png16

    preds, gts = (
        _depth_pngs(Path(pred_dir), "prediction", predictions=True),
        _depth_pngs(Path(gt_dir), "ground truth"),
    )
    common = sorted(set(preds) & set(gts))
    if not common:
        raise DataError(
            "no file name is in both folders",
            Location(pred_dir),
            hint=f"a prediction NAME.png or NAME_depth.png is matched to {gt_dir}/NAME.png",
        )
    acc, rows, resized = MetricAccumulator(), {}, 0
    for image in common:
        pred, gt = read_png16(preds[image]), read_png16(gts[image])
        if pred.shape != gt.shape:  # bring the prediction to the ground truth's grid
            pred = cv2.resize(pred, (gt.shape[1], gt.shape[0]), interpolation=cv2.INTER_LINEAR)
            resized += 1
        row = batch_metrics(
            torch.from_numpy(pred)[None, None],
            torch.from_numpy(gt)[None, None],
            names=[str(gts[image])],
            median_scaling=median_scaling,
        )[0]
        acc.add(row)
        rows[image] = row
    info = {
        "pred_dir": pred_dir,
        "gt_dir": gt_dir,
        "median_scaling": median_scaling,
        "resized": resized,
        "missing_predictions": sorted(set(gts) - set(preds)),
    }
    return Evaluation(name, acc.mean(), acc.images, rows, info)


def write_json(evaluation: Evaluation, path: str) -> None:
    """Write the ``--json`` file atomically."""
    write_atomic(path, evaluation.to_json())
