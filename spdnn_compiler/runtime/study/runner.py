"""``spdnnc experiment run``: train and evaluate every run of a study, then write its results.

Layout of the study folder OUT:

    runs/<run>/seed<k>/      a training run (spdnnc train's files) and its eval.json
    ablation/<spec>/seed<k>/ each spec trained alone in the ablation's setting
    examples/<image>/        input, truth, stereo and each run's prediction (16-bit PNGs)
    results.json             everything below, read by ``spdnnc report``
    tables.txt               the paper's tables as printed

A finished run (its eval.json exists) is skipped; an interrupted one resumes from its last.pt.
"""

from __future__ import annotations

import json
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import torch

from ...fileio import write_atomic
from ..infer.evaluate import evaluate_model
from ..infer.metrics import METRIC_KEYS, Metrics
from ..train.config import TrainConfig
from ..train.model import load_for_inference
from ..train.run import train_run
from .studyfile import RunSpec, Study, load_study

Echo = Callable[[str], None]
TRUTHS = ("exact", "lidar", "stereo")


@dataclass(frozen=True)
class Options:
    """Command-line overrides of the study file."""

    epochs: int | None = None
    seeds: tuple[int, ...] | None = None
    limit: int | None = None
    ablation: bool = False
    device: str = "auto"
    threads: int | None = None


def _channels(run: RunSpec) -> int:
    return 2 if run.input == "gray+seg" else 1


def train_and_eval(
    specs: list[str],
    run: RunSpec,
    study: Study,
    opts: Options,
    data: str,
    folder: Path,
    seed: int,
    echo: Echo,
    init: str | None = None,
) -> dict[str, Any]:
    """One training run (skipped when finished, resumed when interrupted) and its evaluation."""
    from ..train.checkpoint import load

    done = folder / "eval.json"
    if done.is_file():
        echo(f"{folder}: finished, skipped")
        result = dict(json.loads(done.read_text()))
        if (folder / "last.pt").is_file():  # every epoch's row, whichever epoch was best
            result["history"] = load(folder / "last.pt").history
        return result
    settings = study.train.overridden(epochs=opts.epochs, limit=opts.limit)
    epochs = settings.epochs
    cfg = TrainConfig.model_validate(
        {
            **settings.model_dump(),
            "data": data,
            "out": str(folder),
            "model": list(specs),
            "input": run.input,
            "target": run.target,
            "seed": seed,
            "device": opts.device,
            "threads": opts.threads,
            "init": init,
        }
    )
    resume = (folder / "last.pt").is_file()
    if not resume:
        (folder / "config.json").unlink(missing_ok=True)  # died before its first epoch
    echo(
        f"{folder}: {'resuming' if resume else 'training'} ({run.input} -> {run.target}, "
        f"seed {seed}, {epochs} epochs)"
    )
    train_run(cfg, _channels(run), resume, echo)
    loaded = load_for_inference([str(folder / "best.pt")])
    ckpt = loaded.checkpoint
    assert ckpt is not None
    history = load(folder / "last.pt").history
    model, size = loaded.model, loaded.size
    result = {
        "dir": str(folder),
        "history": history,
        "train_seconds": sum(float(r["seconds"]) for r in history),
        "samples_per_s": statistics.median(float(r["samples_per_s"]) for r in history),
        "parameters": ckpt.parameters,
        "converged": load(folder / "last.pt").converged,
        "eval": {
            t: evaluate_model(model, data, inputs=run.input, size=size, truth=t).metrics
            for t in TRUTHS
        },
    }
    write_atomic(done, json.dumps(result, indent=1, sort_keys=True) + "\n")
    return result


def mean_std(rows: list[Metrics]) -> tuple[Metrics, Metrics]:
    """Per-key mean and sample standard deviation over seeds (std None with one seed)."""
    mean: Metrics = {}
    std: Metrics = {}
    for key in METRIC_KEYS:
        values = [float(v) for r in rows if (v := r.get(key)) is not None]
        mean[key] = statistics.fmean(values) if values else None
        std[key] = statistics.stdev(values) if len(values) > 1 else None
    return mean, std


def _runs(
    study: Study, specs: list[str], opts: Options, data: str, out: Path, echo: Echo
) -> dict[str, Any]:
    """Every run of the study, every seed."""
    seeds = opts.seeds or tuple(study.seeds)
    runs: dict[str, Any] = {}
    for run in study.runs:
        per_seed = {}
        for seed in seeds:
            init = None
            if run.kind == "warm":  # train each spec alone, then start the merged model there
                home = out / "runs" / run.name
                parts = {
                    Path(spec).stem: train_and_eval([spec], run, study, opts, data,
                                                    home / "parts" / Path(spec).stem /
                                                    f"seed{seed}", seed, echo)
                    for spec in specs
                }  # fmt: skip
                init = inherit_init(specs, run, parts, home / f"init-seed{seed}.pt")
            folder = out / "runs" / run.name / f"seed{seed}"
            per_seed[str(seed)] = train_and_eval(specs, run, study, opts, data, folder, seed, echo,
                                                 init=init)  # fmt: skip
        means, stds = {}, {}
        for truth in TRUTHS:
            means[truth], stds[truth] = mean_std([s["eval"][truth] for s in per_seed.values()])
        runs[run.name] = {
            "label": run.title,
            "kind": run.kind,
            "input": run.input,
            "target": run.target,
            "seeds": per_seed,
            "mean": means,
            "std": stds,
        }
    return runs


def _ablation(
    study: Study,
    specs: list[str],
    opts: Options,
    data: str,
    out: Path,
    runs: dict[str, Any],
    echo: Echo,
) -> dict[str, Any] | None:
    """Each spec trained alone in the ablation run's setting, beside the merged model."""
    from .baselines import network_cost, step_times

    if study.ablation is None or not opts.ablation:
        return None
    run = next(r for r in study.runs if r.name == study.ablation.run)
    seed = (opts.seeds or tuple(study.seeds))[0]
    networks: dict[str, Any] = {}
    for spec in specs:
        name = Path(spec).stem
        result = train_and_eval(
            [spec], run, study, opts, data, out / "ablation" / name / f"seed{seed}", seed, echo
        )
        networks[name] = {**result, **network_cost([spec], _channels(run))}
    merged_seed = runs[run.name]["seeds"][str(seed)]
    merged = {**merged_seed, **network_cost(specs, _channels(run))}
    warm = _warm(specs, run, study, opts, data, out, seed, networks, merged, echo)
    timing = step_times(specs, run, data, study.train.batch_size)
    return {
        "setting": run.name,
        "networks": networks,
        "merged": merged,
        "warm": warm,
        "step_time": timing,
    }


def inherit_init(specs: list[str], run: RunSpec, parts: dict[str, Any], init: Path) -> str:
    """``init.pt`` for the merged model from the parts' best checkpoints (made once)."""
    from ..train.inherit import inherit, write_init

    if not init.is_file():
        paths = {name: str(Path(r["dir"]) / "best.pt") for name, r in parts.items()}
        init.parent.mkdir(parents=True, exist_ok=True)
        write_init(inherit(specs, paths, _channels(run)), paths, str(init))
    return str(init)


def _warm(
    specs: list[str],
    run: RunSpec,
    study: Study,
    opts: Options,
    data: str,
    out: Path,
    seed: int,
    networks: dict[str, Any],
    scratch: dict[str, Any],
    echo: Echo,
) -> dict[str, Any]:
    """The merged model warm-started from the trained parts, with the scratch model's budget."""
    from .baselines import network_cost

    folder = out / "ablation" / "warm"
    init = inherit_init(specs, run, networks, folder / "init.pt")
    result = train_and_eval(specs, run, study, opts, data, folder / f"seed{seed}", seed, echo,
                            init=init)  # fmt: skip
    best = min(float(r["val_loss"]) for r in scratch["history"])
    reached = [r["epoch"] for r in result["history"] if float(r["val_loss"]) <= best]
    return {
        **result,
        **network_cost(specs, _channels(run)),
        "scratch_best_val_loss": best,
        "epochs_to_scratch_best": reached[0] if reached else None,
    }


def versions() -> dict[str, Any]:
    """The versions a result depends on."""
    import os

    import cv2
    import numpy as np

    from ... import __version__

    return {
        "spdnnc": __version__,
        "python": platform.python_version(),
        "torch": torch.__version__,
        "numpy": np.__version__,
        "opencv": cv2.__version__,
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
        "threads": torch.get_num_threads(),
    }


def run_study(path: str, data: str, out: str, opts: Options, echo: Echo) -> dict[str, Any]:
    """The whole study: runs, baselines, stereo, ablation, examples; writes results.json."""
    from . import baselines
    from .tables import render_tables

    study, base = load_study(path)
    specs = [str(base / s) for s in study.specs]
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    runs = _runs(study, specs, opts, data, root, echo)
    first = next(iter(runs[study.runs[0].name]["seeds"].values()))
    size = load_for_inference([str(Path(first["dir"]) / "best.pt")]).size
    echo("baselines, stereo matching and examples")
    results: dict[str, Any] = {
        "format": "spdnnc-study",
        "version": 1,
        "study": study.name,
        "study_file": str(path),
        "study_yaml": Path(path).read_text(encoding="utf-8"),
        "settings": {
            **study.train.model_dump(),
            "epochs": opts.epochs or study.train.epochs,
            "limit": opts.limit or study.train.limit,
            "seeds": list(opts.seeds or study.seeds),
            "ablation": opts.ablation,
        },
        "versions": versions(),
        "data": baselines.data_info(data, size),
        "model": baselines.model_info(specs, root),
        "runs": runs,
        "baselines": baselines.prior_baselines(data, size),
        "stereo": baselines.stereo_baselines(data, size),
        "best": min(runs, key=lambda n: runs[n]["mean"]["exact"]["mse"]),
        "speed": baselines.model_speed(specs),
        "examples": baselines.examples(study, runs, data, size, root),
        "ablation": _ablation(study, specs, replace(opts), data, root, runs, echo),
    }
    results["seconds"] = time.perf_counter() - start
    write_atomic(root / "results.json", json.dumps(results, indent=1, sort_keys=True) + "\n")
    tables = render_tables(results)
    write_atomic(root / "tables.txt", tables)
    echo(tables)
    echo(f"wrote: {root / 'results.json'}, {root / 'tables.txt'}")
    return results
