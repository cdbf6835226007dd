"""What a study measures besides accuracy: the merged model's cost and graph, its speed, SGBM's
speed, and one training step of the merged model against its parts' steps."""

from __future__ import annotations

import statistics
import time
from functools import lru_cache
from pathlib import Path

import torch

from ...errors import ToolError
from ...fileio import file_sha256
from ...pipeline import compile_paths
from ...render import write_contracted_svg
from ...shapes import graph_cost
from ..data.dataset import DepthDataset
from ..data.io import read_gray
from ..data.sources import open_source
from ..data.stereo import SgbmParams, default_max_disp, post_disparity, raw_disparity
from ..model.build import instantiate, model_input_shape
from ..model.plan import ModelPlan, plan_from_specs
from ..train.losses import masked_mse
from .results import DataInfo, ModelInfo, Speed, StepTime
from .studyfile import RunSpec


def plan_for(specs: tuple[str, ...], channels: int) -> ModelPlan:
    """The merged model of ``specs`` for ``channels`` inputs, compiled once per study process
    and spec content: a file rewritten since compiles again, as in a long-lived process (a
    cluster's worker, a notebook) that runs a changed study."""
    return _plan_for(tuple((spec, _digest(spec)) for spec in specs), channels)


def _digest(path: str) -> str:
    """sha256 of the file's bytes (a spec is small; the compiler bounds it)."""
    try:
        return file_sha256(path)
    except OSError:  # the compiler reports the missing or unreadable file
        return ""


@lru_cache(maxsize=64)
def _plan_for(specs: tuple[tuple[str, str], ...], channels: int) -> ModelPlan:
    return plan_from_specs([spec for spec, _ in specs], channels)


def data_info(data: str, size: tuple[int, int], fingerprint: str) -> DataInfo:
    """The data folder's name, fingerprint, split sizes and the model's input size."""
    source = open_source(Path(data))
    counts = {split: len(source.names(split)) for split in ("train", "val", "test")}
    return DataInfo(name=Path(data).resolve().name, fingerprint=fingerprint, size=size, **counts)


def model_info(specs: list[str], names: list[str], out: Path) -> ModelInfo:
    """Parameters and FLOPs of the merged model, and its contracted graph as SVG when drawable."""
    plan = plan_for(tuple(specs), 1)
    assert plan.graph is not None
    cost = graph_cost(plan.graph)
    svg: str | None = "contracted.svg"
    try:
        write_contracted_svg(compile_paths(specs).merge, out / "contracted.svg")  # the drawing
    except ToolError:
        svg = None
    return ModelInfo(
        parameters=cost.params,
        flops=cost.flops,
        contracted_svg=svg,
        specs=names,
        sha256=plan.source_sha256,
    )


def network_cost(specs: list[str], channels: int) -> tuple[int, int]:
    """Parameters and FLOPs per sample of specs merged (one spec: that network alone)."""
    plan = plan_for(tuple(specs), channels)
    assert plan.graph is not None
    cost = graph_cost(plan.graph)
    return cost.params, cost.flops


def sgbm_seconds_per_megapixel(data: str, pairs: int = 3) -> float:
    """Time of raw + post-processed SGBM on a few test pairs at their own size, per megapixel."""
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


def model_speed(specs: list[str], data: str, repeats: int = 20) -> Speed:
    """Eager inference of the merged model at batch 1 (s/MP, fps), and SGBM's s/MP."""
    model = instantiate(plan_for(tuple(specs), 1)).eval()
    shape = model_input_shape(model)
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
    return Speed(
        model_seconds_per_megapixel=seconds / pixels,
        model_fps=1 / seconds,
        backend="eager",
        threads=torch.get_num_threads(),
        sgbm_seconds_per_megapixel=sgbm_seconds_per_megapixel(data),
    )


def step_times(
    specs: dict[str, str], run: RunSpec, data: str, batch_size: int, repeats: int = 7
) -> StepTime:
    """One training step of the merged model against the parts' steps on the same batch."""
    channels = run.input.channels
    merged = instantiate(plan_for(tuple(specs.values()), channels))
    parts = {name: instantiate(plan_for((s,), channels)) for name, s in specs.items()}
    shape = model_input_shape(merged)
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
    return StepTime(
        merged_seconds=merged_seconds,
        separate_seconds=separate,
        ratio=merged_seconds / separate,
        per_network=per_network,
        batch=int(x.shape[0]),
        repeats=repeats,
    )


def train_flops(flops: int | None, samples: int, epochs: int) -> float:
    """Training FLOPs of a run: forward + backward (3x the forward) per sample and epoch."""
    return 3.0 * float(flops or 0) * samples * epochs
