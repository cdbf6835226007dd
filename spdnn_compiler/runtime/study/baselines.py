"""What a study compares its models with, each a :class:`.results.Method` with per-image metrics.

- ``constant``: the mean training target depth everywhere; ``row_mean``: every pixel of row y
  predicts the mean depth of row y over the training targets (a road scene's ground-plane
  prior); ``mean_map``: every pixel predicts its own mean over the training targets.
- ``sgbm_raw``/``sgbm_post``: the SGBM targets themselves, at the model's size; ``raw`` is
  scored on the pixels it covers, and its coverage is reported beside it.
- ``class_mean_map_<labels>``: every pixel predicts the mean training target depth of its own
  class at that pixel (the labels the gray+seg runs were fed, exact or predicted): the prior
  that sees what a gray+seg model sees; where a (class, pixel) never occurs, the pixel's mean.
- ``voting``: the mean of the ablation parts' predictions (the paper's "voting approach").
"""

from __future__ import annotations

import statistics
from collections.abc import Callable, Iterable
from typing import Any

import torch

from ..data.camera import MAX_DEPTH
from ..data.classes import NUM_CLASSES
from ..data.dataset import DepthDataset
from ..data.inputs import Inputs
from ..infer.evaluate import TRUTHS, predict_batch
from ..infer.metrics import MetricAccumulator, Metrics, batch_metrics
from .results import NO_SEED, Method, SeedResult
from .runs import Job, job_for

Predict = Callable[[dict[str, Any]], tuple[torch.Tensor, torch.Tensor | None]]


def loader(
    data: str,
    split: str,
    size: tuple[int, int],
    target: str = "post",
    truth: str = "exact",
    inputs: str = "gray",
) -> torch.utils.data.DataLoader:
    """Batches of 8 of one split at the model's size."""
    dataset = DepthDataset(data, split, inputs, target, size, truth=truth)  # type: ignore[arg-type]
    return torch.utils.data.DataLoader(dataset, batch_size=8)


def score(
    predict: Predict, data: str, size: tuple[int, int], truth: str, inputs: str = "gray"
) -> tuple[Metrics, dict[str, Metrics]]:
    """Mean and per-image metrics of a prediction function (batch -> (depth m, mask)) on test."""
    stereo = truth == "stereo"
    acc, rows = MetricAccumulator(), {}
    for batch in loader(data, "test", size, truth="exact" if stereo else truth, inputs=inputs):
        gt = (
            torch.where(batch["target_valid"], batch["target"] * MAX_DEPTH, 0.0)
            if stereo
            else batch["depth"]
        )
        pred, mask = predict(batch)
        for name, row in zip(
            batch["name"], batch_metrics(pred, gt, mask, names=batch["name"]), strict=True
        ):
            acc.add(row)
            rows[name] = row
    return acc.mean(), rows


def scored(predict: Predict, data: str, size: tuple[int, int], inputs: str = "gray") -> SeedResult:
    """A method's result against every truth."""
    evals = {t: score(predict, data, size, t, inputs) for t in TRUTHS}
    return SeedResult(
        eval={t: e[0] for t, e in evals.items()},
        per_image={t: e[1] for t, e in evals.items()},
    )


def train_maps(data: str, size: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """Sums and counts (H, W) of the post-processed training targets in metres."""
    sums = torch.zeros(size, dtype=torch.float64)
    counts = torch.zeros(size, dtype=torch.float64)
    for batch in loader(data, "train", size):
        valid = batch["target_valid"].double()  # (B, 1, H, W)
        sums += ((batch["target"] * MAX_DEPTH).double() * valid).sum((0, 1))
        counts += valid.sum((0, 1))
    return sums, counts


def prior_images(data: str, size: tuple[int, int]) -> dict[str, tuple[str, torch.Tensor]]:
    """The three priors as (label, (H, W) depth in metres)."""
    sums, counts = train_maps(data, size)
    constant = float(sums.sum() / counts.sum().clamp(min=1))
    row_sum, row_count = sums.sum(1), counts.sum(1)  # (H,)
    rows = torch.where(row_count > 0, row_sum / row_count.clamp(min=1), constant)
    pixels = torch.where(counts > 0, sums / counts.clamp(min=1), rows[:, None].expand(size))
    return {
        "constant": ("Constant mean", torch.full(size, constant)),
        "row_mean": ("Row-mean prior", rows[:, None].expand(size).float()),
        "mean_map": ("Mean depth map", pixels.float()),
    }


def prior_baselines(data: str, size: tuple[int, int]) -> dict[str, Method]:
    """The constant, row-mean and per-pixel mean priors of the post-processed training targets."""
    out = {}
    for key, (label, image) in prior_images(data, size).items():

        def predict(batch: dict[str, Any], image: torch.Tensor = image) -> tuple[Any, None]:
            return image.expand(len(batch["name"]), 1, *size), None

        result = scored(predict, data, size)
        out[key] = Method(label=label, kind="prior", seeds={NO_SEED: result})
    return out


def stereo_baselines(data: str, size: tuple[int, int]) -> dict[str, Method]:
    """SGBM raw and post-processed depth against the exact and the LIDAR-like truth."""
    out = {}
    for target, label in (("raw", "SGBM raw"), ("post", "SGBM post")):
        covered: list[float] = []
        evals, per_image = {}, {}
        for truth in ("exact", "lidar"):
            acc, rows = MetricAccumulator(), {}
            for batch in loader(data, "test", size, target=target, truth=truth):
                pred = batch["target"] * MAX_DEPTH
                mask = batch["target_valid"] & batch["valid"]
                covered += batch["target_valid"].float().mean((1, 2, 3)).tolist()
                metrics = batch_metrics(pred, batch["depth"], mask, names=batch["name"])
                for name, row in zip(batch["name"], metrics, strict=True):
                    acc.add(row)
                    rows[name] = row
            evals[truth], per_image[truth] = acc.mean(), rows
        seed = SeedResult(eval=evals, per_image=per_image)
        out[f"sgbm_{target}"] = Method(
            label=label,
            kind="stereo",
            target=target,
            coverage=statistics.fmean(covered),
            seeds={NO_SEED: seed},
        )
    return out


def voting(
    models: list[torch.nn.Module], data: str, size: tuple[int, int], inputs: str
) -> SeedResult:
    """The mean of the parts' depth predictions (one seed's parts), scored like a model."""

    def predict(batch: dict[str, Any]) -> tuple[torch.Tensor, None]:
        preds = torch.stack([predict_batch(m, batch["input"]) for m in models])  # (P, B, 1, H, W)
        return preds.mean(0), None

    return scored(predict, data, size, inputs)


VOID_BIN = NUM_CLASSES  # void and any id out of range share the last bin


def class_ids(inputs: torch.Tensor) -> torch.Tensor:
    """The class ids (B, H, W) of a gray+seg input (B, 2, H, W) (its second channel is the id
    / (NUM_CLASSES - 1)); void and out-of-range ids in the VOID_BIN."""
    ids = torch.round(inputs[:, 1] * (NUM_CLASSES - 1)).long()
    return torch.where((ids >= 0) & (ids < NUM_CLASSES), ids, VOID_BIN)


def class_pixel_table(
    batches: Iterable[dict[str, Any]], size: tuple[int, int], fallback: torch.Tensor
) -> torch.Tensor:
    """The mean target depth in metres per (class, pixel), (NUM_CLASSES + 1, H, W), over the
    valid targets of ``batches`` (gray+seg inputs); ``fallback`` (H, W) where a (class,
    pixel) never has a target."""
    bins = NUM_CLASSES + 1
    sums = torch.zeros(bins, *size, dtype=torch.float64)
    counts = torch.zeros(bins, *size, dtype=torch.float64)
    for batch in batches:
        ids = class_ids(batch["input"])  # (B, H, W)
        valid = batch["target_valid"][:, 0].double()
        depth = (batch["target"][:, 0] * MAX_DEPTH).double() * valid
        onehot = torch.nn.functional.one_hot(ids, bins).permute(0, 3, 1, 2).double()
        sums += (onehot * depth[:, None]).sum(0)
        counts += (onehot * valid[:, None]).sum(0)
    means = sums / counts.clamp(min=1)
    return torch.where(counts > 0, means, fallback.double()[None]).float()


def class_pixel_predict(table: torch.Tensor) -> Predict:
    """The prediction of a (class, pixel) table: each pixel its class's mean there."""

    def predict(batch: dict[str, Any]) -> tuple[torch.Tensor, None]:
        ids = class_ids(batch["input"])  # (B, H, W)
        picked = torch.gather(table.expand(ids.shape[0], *table.shape), 1, ids[:, None])
        return picked, None  # (B, 1, H, W)

    return predict


def class_pixel_baselines(
    folders: dict[str, str], data: str, size: tuple[int, int]
) -> dict[str, Method]:
    """The per-(class, pixel) mean depth prior for each kind of labels the gray+seg runs were
    fed (``folders``: labels -> the data folder with those labels), as class_mean_map_<labels>."""
    fallback = prior_images(data, size)["mean_map"][1]
    out = {}
    for labels, folder in folders.items():
        table = class_pixel_table(loader(folder, "train", size, inputs="gray+seg"), size, fallback)
        result = scored(class_pixel_predict(table), folder, size, inputs="gray+seg")
        out[f"class_mean_map_{labels}"] = Method(
            label=f"Class-pixel mean ({labels} labels)",
            kind="prior",
            input="gray+seg",
            seg=labels,
            seeds={NO_SEED: result},
        )
    return out


def label_folders(job: Job) -> dict[str, str]:
    """The data folder of each kind of labels the study's gray+seg runs are fed."""
    runs = [r for r in job.study.runs if r.input is Inputs.GRAY_SEG]
    return {job.study.seg_of(r): job_for(job, r).data for r in runs}
