"""``spdnnc experiment run``: train and evaluate every run of a study, then write its results.

Layout of the study folder OUT:

    runs/<run>/seed<k>/                 a training run (spdnnc train's files) and its eval.json
    runs/<run>/parts/<spec>/seed<k>/    kind: warm: each spec trained alone first
    ablation/parts/<spec>/seed<k>/      each spec alone in the ablation's setting, every seed
    ablation/warm/seed<k>/              the merged model warm-started from those parts
    ablation/compute/<spec>/seed<k>/    each spec alone with the merged model's training FLOPs
    runs/segmenter/run/, data/          seg: predicted: the segmenter and the depth data with
                                        its labels (links + semantic/)
    examples/<image>/                   input, truth, stereo and each run's prediction
    results.json                        :class:`.results.StudyResults`, read by spdnnc report
    tables.txt                          the same tables as the report, as text

A finished run is reused when its settings, data and model are unchanged (:mod:`.runs`); an
interrupted one resumes from its last.pt.
"""

from __future__ import annotations

import os
import platform
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from ... import __version__
from ...errors import Location, ModelError
from ...fileio import refuse_aliases, write_atomic
from ..data.fingerprint import data_fingerprint
from ..lock import folder_lock
from ..model.load import load_for_inference
from . import baselines, measures
from .ablation_runs import run_ablation
from .claims import study_claims
from .cluster import train_on_cluster
from .cluster_session import Cluster, session
from .examples import examples
from .results import VERSION, Method, SegmenterInfo, StudyResults, stored_name
from .runs import (
    Echo,
    Job,
    StudyOptions,
    method_of,
    parts_of,
    train_and_eval,
    train_together,
    warm_seed,
)
from .segmenter import run_segmenter
from .studyfile import QUICK_LIMIT, Study, read_study
from .tables import render_tables
from .verdicts import family_record, recorded_family


def study_runs(job: Job, specs: dict[str, str], seeds: tuple[int, ...]) -> dict[str, Method]:
    """Every run of the study, every seed."""
    runs = {}
    for run in job.study.runs:
        per_seed = {}
        home = job.root / "runs" / run.name
        if run.kind != "warm":  # every seed in one pass (spdnnc train --seeds)
            train_together(job, list(specs.values()), run, home, seeds)
        for seed in seeds:
            if run.kind == "warm":  # each spec alone, then the merged model from there
                parts = parts_of(job, specs, run, home / "parts", seed)
                per_seed[str(seed)] = warm_seed(job, specs, run, parts, home, seed)
            else:
                per_seed[str(seed)] = train_and_eval(
                    job, list(specs.values()), run, home / f"seed{seed}", seed
                )
        runs[run.name] = method_of(job.study, run, run.kind, per_seed, list(specs.values()))
    return runs


def versions() -> dict[str, Any]:
    """The versions a result depends on."""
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


def _settings(study: Study, opts: StudyOptions, seeds: tuple[int, ...]) -> dict[str, Any]:
    dumped = study.train.overridden(epochs=opts.epochs, limit=opts.limit).model_dump(mode="json")
    return {**dumped, "seeds": list(seeds), "ablation": opts.ablation, "quick": opts.quick}


def sized(study: Study, opts: StudyOptions) -> tuple[Study, StudyOptions]:
    """The study and options as run: ``--quick`` shrinks both (:meth:`Study.quick`, at most
    :data:`QUICK_LIMIT` training samples); explicit ``--epochs``/``--seeds``/``--limit`` win."""
    if not opts.quick:
        return study, opts
    return study.quick(), replace(opts, limit=opts.limit or QUICK_LIMIT)


def run_study(path: str, data: str, out: str, opts: StudyOptions, echo: Echo) -> StudyResults:
    """The whole study: runs, baselines, stereo, ablation, examples, claims; writes results.json
    and tables.txt. One writer per study folder (:func:`..lock.folder_lock`); the study's
    inputs (its file, specs, data) may not lie inside it, nor it inside them."""
    study, base, names, _ = read_study(path)
    specs = [base / s for s in study.specs]
    refuse_aliases(Path(out), [Path(path), Path(data), *specs], "study folder")
    if opts.seg_data:
        refuse_aliases(Path(out), [Path(opts.seg_data)], "study folder")
    with folder_lock(out, "study folder"), session(opts.cluster, study.cluster) as cluster:
        return _run_study(path, data, out, opts, echo, cluster)


def _run_study(
    path: str, data: str, out: str, opts: StudyOptions, echo: Echo, cluster: Cluster | None = None
) -> StudyResults:
    study, base, names, wide = read_study(path)
    study, opts = sized(study, opts)
    specs = dict(zip(names, (str(base / s) for s in study.specs), strict=True))
    wide_file = study.ablation.wide if study.ablation else None
    wide_spec = (wide, str(base / wide_file)) if wide and wide_file else None
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    job = Job(study, opts, data, root, data_fingerprint(data), echo)
    segmenter = None
    if study.predicted:
        job, segmenter = _with_labels(job, base, path)
    seeds = opts.seeds or tuple(study.seeds)
    if cluster is not None:  # the trainings as tasks there; without, each is trained below
        train_on_cluster(cluster, job, specs, seeds, wide_spec)
    runs = study_runs(job, specs, seeds)
    size = _size(job, runs)
    echo("baselines, stereo matching and examples")
    results = StudyResults(
        format="spdnnc-study",
        version=VERSION,
        study=study.name,
        study_file=stored_name(path),
        study_yaml=Path(path).read_text(encoding="utf-8"),
        settings=_settings(study, opts, seeds),
        versions=versions(),
        data=measures.data_info(data, size, job.fingerprint),
        model=measures.model_info(list(specs.values()), names, root),
        seg=study.seg,
        segmenter=segmenter,
        runs=runs,
        run_order=list(runs),
        baselines={
            **baselines.prior_baselines(data, size),
            **baselines.stereo_baselines(data, size),
            **baselines.class_pixel_baselines(baselines.label_folders(job), data, size),
        },
        best=max(runs, key=lambda n: runs[n].mean("exact")["psnr"] or -1e9),
        speed=measures.model_speed(list(specs.values()), data),
        examples=examples(job, runs, size),
        ablation=run_ablation(job, specs, runs, seeds, wide_spec) if opts.ablation else None,
    )
    return _finish(results, root, start, echo)


def _finish(results: StudyResults, root: Path, start: float, echo: Echo) -> StudyResults:
    """The results with their claims and wall time, written as results.json and tables.txt."""
    family = recorded_family(results)  # the study file's: kept with the claims it decides
    results = results.model_copy(
        update={
            "claims": study_claims(results, family),
            "family": family_record(family),
            "seconds": time.perf_counter() - start,
        }
    )
    write_atomic(root / "results.json", results.to_json())
    tables = render_tables(results)
    write_atomic(root / "tables.txt", tables)
    echo(tables)
    echo(f"wrote: {root / 'results.json'}, {root / 'tables.txt'}")
    return results


def _with_labels(job: Job, base: Path, path: str) -> tuple[Job, SegmenterInfo]:
    """The job with the segmenter's predicted labels (seg: predicted)."""
    if job.opts.seg_data is None:
        raise ModelError(
            "the study feeds predicted labels (seg: predicted) but no --seg-data was given",
            Location(path),
            hint="render scenes disjoint from --data (spdnnc data synth --seed <another>) and "
            "pass them as --seg-data; or use seg: exact",
        )
    job.echo(f"segmentation model on {job.opts.seg_data} (seg: predicted)")
    info, labels = run_segmenter(job, base, job.opts.seg_data)
    return replace(job, labels=labels), info


def _size(job: Job, runs: dict[str, Method]) -> tuple[int, int]:
    """The model's input size (height, width), from the first run's checkpoint."""
    first = next(iter(runs.values())).trainings()[0]
    return load_for_inference([str(job.root / first.dir / "best.pt")]).size
