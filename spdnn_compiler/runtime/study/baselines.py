"""What a study compares its models with: priors, stereo matching itself, costs and speeds.

- ``row_mean``: every pixel of row y predicts the mean depth of row y over the training
  targets (a road scene's ground-plane prior); ``constant``: the mean target depth everywhere.
- ``raw``/``post``: the SGBM targets themselves, at the model's size; ``raw`` is scored on the
  pixels it covers, and its coverage is reported beside it.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ...errors import ToolError
from ..data.camera import MAX_DEPTH
from ..data.dataset import DepthDataset
from ..data.io import write_png, write_png16
from ..infer.metrics import MetricAccumulator, Metrics, batch_metrics
from .studyfile import RunSpec, Study

TRUTHS = ("exact", "lidar", "stereo")


def _loader(
    data: str,
    split: str,
    size: tuple[int, int],
    target: str = "post",
    truth: str = "exact",
    inputs: str = "gray",
) -> torch.utils.data.DataLoader:
    dataset = DepthDataset(data, split, inputs, target, size, truth=truth)  # type: ignore[arg-type]
    return torch.utils.data.DataLoader(dataset, batch_size=8)


def data_info(data: str, size: tuple[int, int]) -> dict[str, Any]:
    """Sizes of the splits and the model's input size."""
    from ..data.sources import open_source

    source = open_source(Path(data))
    return {
        "path": str(Path(data).resolve()),
        "size": list(size),
        **{split: len(source.names(split)) for split in ("train", "val", "test")},
    }


def model_info(specs: list[str], out: Path) -> dict[str, Any]:
    """Parameters and FLOPs of the merged model, and its contracted graph as SVG when drawable."""
    from ...pipeline import compile_paths
    from ...shapes import graph_cost

    compiled = compile_paths(specs)
    cost = graph_cost(compiled.merge.contracted)
    svg: str | None = "contracted.svg"
    try:
        from ...render import write_contracted_svg

        write_contracted_svg(compiled.merge, out / "contracted.svg")
    except ToolError:
        svg = None
    return {
        "parameters": cost.params,
        "flops": cost.flops,
        "contracted_svg": svg,
        "specs": [Path(s).stem for s in specs],
    }


def network_cost(specs: list[str], channels: int) -> dict[str, int]:
    """Parameters and FLOPs per sample of specs merged (one spec: that network alone)."""
    from ...pipeline import compile_paths
    from ...shapes import graph_cost

    cost = graph_cost(compile_paths(specs, channels).merge.contracted)
    return {"parameters": cost.params, "flops": cost.flops}


def _score(pred_fn: Any, data: str, size: tuple[int, int], truth: str) -> Metrics:
    """Mean metrics of a prediction function (batch -> (pred depth, mask)) on the test split."""
    stereo = truth == "stereo"
    acc = MetricAccumulator()
    for batch in _loader(data, "test", size, truth="exact" if stereo else truth):
        gt = (
            torch.where(batch["target_valid"], batch["target"] * MAX_DEPTH, 0.0)
            if stereo
            else batch["depth"]
        )
        pred, mask = pred_fn(batch)
        for row in batch_metrics(pred, gt, mask, names=batch["name"]):
            acc.add(row)
    return acc.mean()


def prior_baselines(data: str, size: tuple[int, int]) -> dict[str, Any]:
    """The row-mean and constant priors of the post-processed training targets."""
    h, _ = size
    sums, counts = torch.zeros(h, dtype=torch.float64), torch.zeros(h, dtype=torch.float64)
    for batch in _loader(data, "train", size):
        depth = (batch["target"] * MAX_DEPTH).double() * batch["target_valid"]
        sums += depth.sum((0, 1, 3))
        counts += batch["target_valid"].double().sum((0, 1, 3))
    constant = float(sums.sum() / counts.sum().clamp(min=1))
    rows = torch.where(counts > 0, sums / counts.clamp(min=1), constant).float()
    priors = {
        "row_mean": ("Row-mean prior", rows[:, None].expand(size)),
        "constant": ("Constant mean", torch.full(size, constant)),
    }
    out: dict[str, Any] = {}
    for name, (label, image) in priors.items():

        def predict(batch: dict[str, Any], image: torch.Tensor = image) -> tuple[Any, None]:
            return image.expand(len(batch["name"]), 1, *size), None

        out[name] = {"label": label, "eval": {t: _score(predict, data, size, t) for t in TRUTHS}}
    return out


def stereo_baselines(data: str, size: tuple[int, int]) -> dict[str, Any]:
    """SGBM raw and post-processed depth against the ground truth, and SGBM's speed."""
    out: dict[str, Any] = {}
    for target, label in (("raw", "SGBM raw"), ("post", "SGBM post")):
        covered: list[float] = []
        results = {}
        for truth in ("exact", "lidar"):
            acc = MetricAccumulator()
            for batch in _loader(data, "test", size, target=target, truth=truth):
                pred = batch["target"] * MAX_DEPTH
                mask = batch["target_valid"] & batch["valid"]
                covered += batch["target_valid"].float().mean((1, 2, 3)).tolist()
                for row in batch_metrics(pred, batch["depth"], mask, names=batch["name"]):
                    acc.add(row)
            results[truth] = acc.mean()
        out[target] = {"label": label, "eval": results, "coverage": statistics.fmean(covered)}
    out["seconds_per_megapixel"] = sgbm_seconds_per_megapixel(data)
    return out


def sgbm_seconds_per_megapixel(data: str, pairs: int = 3) -> float:
    """Time of raw + post-processed SGBM on a few test pairs at their own size, per megapixel."""
    from ..data.io import read_gray
    from ..data.sources import open_source
    from ..data.stereo import SgbmParams, default_max_disp, post_disparity, raw_disparity

    source = open_source(Path(data))
    times = []
    for name in (source.names("test") or source.names())[:pairs]:
        sample = source.samples[name]
        left, right = read_gray(sample.left), read_gray(sample.right)
        params = SgbmParams(max_disp=default_max_disp(left.shape[1]))
        start = time.perf_counter()
        raw_disparity(left, right, params)
        post_disparity(left, right, params)
        times.append((time.perf_counter() - start) / (left.size / 1e6))
    return statistics.median(times)


def model_speed(specs: list[str], repeats: int = 20) -> dict[str, Any]:
    """Eager inference of the merged model at batch 1: seconds per megapixel and fps."""
    from ..train.model import instantiate, plan_from_specs

    model = instantiate(plan_from_specs(specs)).eval()
    shape = getattr(model, "spdnn_input_shape", (1, 80, 264))
    x = torch.rand(1, *shape)
    with torch.inference_mode():
        for _ in range(3):
            model(x)
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            model(x)
            times.append(time.perf_counter() - start)
    seconds = statistics.median(times)
    pixels = shape[1] * shape[2] / 1e6
    return {
        "model_seconds_per_megapixel": seconds / pixels,
        "model_fps": 1 / seconds,
        "backend": "eager",
        "threads": torch.get_num_threads(),
    }


def _png_depth(path: Path, depth: torch.Tensor) -> str:
    write_png16(path, depth.squeeze().numpy().astype(np.float32))
    return str(path)


def examples(
    study: Study, runs: dict[str, Any], data: str, size: tuple[int, int], root: Path
) -> list[dict[str, Any]]:
    """A few test images with the truth, the stereo target and every run's prediction (seed 0)."""
    from ..infer.evaluate import predict_batch
    from ..train.model import load_for_inference

    count = study.examples
    if not count:
        return []
    base = DepthDataset(data, "test", "gray", "post", size)
    names = base.names[:count]
    found: list[dict[str, Any]] = []
    for index, name in enumerate(names):
        item = base[index]
        folder = root / "examples" / name
        gray = (item["input"][0].numpy() * 255).round().astype(np.uint8)
        write_png(folder / "input.png", gray)
        stereo = torch.where(item["target_valid"], item["target"] * MAX_DEPTH, 0.0)
        found.append(
            {
                "name": name,
                "input": str(folder / "input.png"),
                "truth": _png_depth(folder / "truth.png", item["depth"]),
                "stereo": _png_depth(folder / "stereo.png", stereo),
                "predictions": {},
            }
        )
    for run in study.runs:
        seed_runs = runs[run.name]["seeds"]
        first = Path(next(iter(seed_runs.values()))["dir"])
        model = load_for_inference([str(first / "best.pt")])
        dataset = DepthDataset(data, "test", run.input, "post", size)
        for index, entry in enumerate(found):
            pred = predict_batch(model.model, dataset[index]["input"][None])
            path = root / "examples" / entry["name"] / f"{run.name}.png"
            entry["predictions"][run.name] = _png_depth(path, pred)
    for entry in found:  # paths relative to the study folder
        for key in ("input", "truth", "stereo"):
            entry[key] = str(Path(entry[key]).relative_to(root))
        entry["predictions"] = {
            k: str(Path(v).relative_to(root)) for k, v in entry["predictions"].items()
        }
    return found


def step_times(
    specs: list[str], run: RunSpec, data: str, batch_size: int, repeats: int = 7
) -> dict[str, Any]:
    """One training step of the merged model against the parts' steps on the same batch."""
    from ..train.model import instantiate, plan_from_specs
    from ..train.trainer import masked_mse

    channels = 2 if run.input == "gray+seg" else 1
    merged = instantiate(plan_from_specs(specs, channels))
    parts = {Path(s).stem: instantiate(plan_from_specs([s], channels)) for s in specs}
    shape = getattr(merged, "spdnn_input_shape", (channels, 80, 264))
    dataset = DepthDataset(data, "train", run.input, run.target.value, (shape[1], shape[2]))
    batch = next(iter(torch.utils.data.DataLoader(dataset, batch_size=batch_size)))
    x, target, valid = batch["input"], batch["target"], batch["target_valid"]

    def median_step(model: torch.nn.Module) -> float:
        optimizer = torch.optim.SGD(model.parameters(), lr=1e-3, momentum=0.9, nesterov=True)
        model.train()
        times = []
        for i in range(repeats + 2):  # two warm-up steps
            start = time.perf_counter()
            loss = masked_mse(model(x), target, valid)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            if i >= 2:
                times.append(time.perf_counter() - start)
        return statistics.median(times)

    per_network = {name: median_step(model) for name, model in parts.items()}
    merged_seconds = median_step(merged)
    separate = sum(per_network.values())
    return {
        "merged_seconds": merged_seconds,
        "separate_seconds": separate,
        "ratio": merged_seconds / separate,
        "per_network": per_network,
        "batch": int(x.shape[0]),
        "repeats": repeats,
    }
