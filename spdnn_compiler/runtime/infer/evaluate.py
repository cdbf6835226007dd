"""``spdnnc eval``: a checkpoint on a data split (predicted depth files against ground truth:
:mod:`.lidar_eval`).

Metrics are those of :mod:`metrics` (docs/metrics.md): the paper's eight on clip(depth / 80 m,
0, 1) and the KITTI ones on metric depth, per image, then averaged over images.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import torch

from ...errors import DataError, Location
from ...fileio import write_atomic
from ..data.camera import MAX_DEPTH
from ..data.dataset import DepthDataset
from .engines.base import Engine, finite
from .evalrecords import (
    CheckpointInfo,
    EngineSettings,
    EvalDocument,
    FolderInfo,
    Scored,
    document,
)
from .metrics import MetricAccumulator, Metrics, batch_metrics, format_kitti_table, format_table
from .options import Truth

TRUTHS = tuple(t.value for t in Truth)


@dataclass
class Evaluation:
    """Mean metrics of one method over a set of images, the per-image rows, and what was
    evaluated (a checkpoint on a data split, or prediction files against ground truth)."""

    name: str
    metrics: Metrics
    images: int
    per_image: dict[str, Metrics]
    info: CheckpointInfo | FolderInfo

    def document(self) -> EvalDocument:
        """The ``--json`` document, typed (:mod:`.evalrecords`)."""
        scored = Scored(
            name=self.name, images=self.images, metrics=self.metrics, per_image=self.per_image
        )
        return document(scored, self.info)

    def to_json(self) -> str:
        """The ``--json`` document: ``metrics`` has exactly the METRIC_KEYS; keys sorted."""
        body = self.document().given()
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


def eval_dataset(
    data: str, split: str, inputs: str, size: tuple[int, int], truth: str
) -> DepthDataset:
    """The split :func:`evaluate_model` scores (its files checked); an empty one refused."""
    stereo = truth == "stereo"
    dataset = DepthDataset(data, split, inputs, "post", size, truth="exact" if stereo else truth)  # type: ignore[arg-type]
    if not dataset.names:
        raise DataError(
            f"the '{split}' split is empty",
            Location(data),
            hint="make more samples: spdnnc data synth --count N",
        )
    return dataset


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
    dataset: DepthDataset | None = None,
) -> Evaluation:
    """A model's metrics on a split of a data folder, at the model's input size.

    ``engine`` (:mod:`.engines`) runs the model when given; otherwise eager torch.
    ``flip_average``: each prediction averaged with that of the mirrored image (twice the cost).
    ``dataset``: that split already opened by :func:`eval_dataset` (else it is opened here).
    """
    stereo = truth == "stereo"
    if dataset is None:
        dataset = eval_dataset(data, split, inputs, size, truth)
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
    info = CheckpointInfo(
        split=split,
        truth=truth,
        data=str(data),
        median_scaling=median_scaling,
        flip_average=flip_average,
    )
    if engine is not None:
        info.engine = EngineSettings.model_validate(engine.settings())
    return Evaluation(name, acc.mean(), acc.images, rows, info)


def write_json(evaluation: Evaluation, path: str) -> None:
    """Write the ``--json`` file atomically."""
    write_atomic(path, evaluation.to_json())
