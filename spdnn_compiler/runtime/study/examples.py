"""The study's example images: input, truth, stereo target and each run's prediction (seed 0's
best checkpoint), as 16-bit depth PNGs under ``OUT/examples/<image>/``, named relatively."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..data.camera import MAX_DEPTH
from ..data.dataset import DepthDataset
from ..data.io import write_png, write_png16
from ..infer.evaluate import predict_batch
from ..model.load import load_for_inference
from .results import Example, Method
from .runs import Job, job_for


@dataclass
class _Drawn:
    """One example image's files, relative to the study folder, as they are written."""

    name: str
    input: str
    truth: str
    stereo: str
    predictions: dict[str, str] = field(default_factory=dict)  # by run name


def _png_depth(path: Path, depth: torch.Tensor, root: Path) -> str:
    write_png16(path, depth.squeeze().numpy().astype(np.float32))
    return path.relative_to(root).as_posix()


def examples(job: Job, runs: dict[str, Method], size: tuple[int, int]) -> list[Example]:
    """A few test images with the truth, the stereo target and every run's prediction (a
    gray+seg run on predicted labels sees them here too)."""
    study, data, root = job.study, job.data, job.root
    if not study.examples:
        return []
    base = DepthDataset(data, "test", "gray", "post", size)
    drawn: list[_Drawn] = []
    for index, name in enumerate(base.names[: study.examples]):
        item = base[index]
        folder = root / "examples" / name
        gray = (item["input"][0].numpy() * 255).round().astype(np.uint8)
        write_png(folder / "input.png", gray)
        stereo = torch.where(item["target_valid"], item["target"] * MAX_DEPTH, 0.0)
        drawn.append(
            _Drawn(
                name=name,
                input=(folder / "input.png").relative_to(root).as_posix(),
                truth=_png_depth(folder / "truth.png", item["depth"], root),
                stereo=_png_depth(folder / "stereo.png", stereo, root),
            )
        )
    for run in study.runs:
        trainings = runs[run.name].trainings()
        if not trainings:
            continue
        model = load_for_inference([str(root / trainings[0].dir / "best.pt")])
        dataset = DepthDataset(job_for(job, run).data, "test", run.input, "post", size)
        for index, entry in enumerate(drawn):
            pred = predict_batch(model.model, dataset[index]["input"][None])
            path = root / "examples" / entry.name / f"{run.name}.png"
            entry.predictions[run.name] = _png_depth(path, pred, root)
    return [
        Example(
            name=e.name, input=e.input, truth=e.truth, stereo=e.stereo, predictions=e.predictions
        )
        for e in drawn
    ]
