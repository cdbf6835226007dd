"""One training run of a study and its evaluation, reused only when nothing it depends on changed.

A finished run (its ``eval.json`` exists) records a *stamp*: the settings that define what it
computes, the data folder's fingerprint and the sha256 of the model's code. It is reused only
when the stamp equals what the study asks now; otherwise the runner names what differs and
either retrains (``--rerun-changed``: the old folder is moved to ``<folder>.stale``) or refuses.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import statistics
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from ...errors import DataError, Location, ModelError, SpdnnError
from ...fileio import file_sha256, parse_json, read_bounded, write_atomic
from ..data.fingerprint import data_fingerprint, recorded
from ..data.inputs import Inputs
from ..data.sources import open_source
from ..infer.evaluate import TRUTHS, evaluate_model
from ..model import checkpoint
from ..model.config import TrainConfig
from ..model.load import load_for_inference
from ..train.inherit import inherit, write_init
from ..train.run import train_run
from ..train.seeds import train_seeds
from .measures import network_cost, plan_for
from .results import Method, SeedResult, Training
from .stamp import InitKey, InitRecord, Stamp, recorded_stamp, stamp_changes, stamp_of
from .studyfile import RunSpec, Study

Echo = Callable[[str], None]
MAX_EVAL_BYTES = 64 << 20
UNCHANGED = "(unchanged)"  # an interrupted run's stamp: its data is checked by data.json


@dataclass(frozen=True)
class StudyOptions:
    """Command-line overrides of the study file."""

    epochs: int | None = None
    seeds: tuple[int, ...] | None = None
    limit: int | None = None
    ablation: bool = False
    device: str = "auto"
    threads: int | None = None
    rerun_changed: bool = False
    seg_data: str | None = None  # seg: predicted: the segmenter's data folder
    quick: bool = False  # the study sized to minutes (Study.quick, QUICK_LIMIT samples)
    cluster: str | None = None  # --cluster (cluster.py); wins over the study file's


@dataclass(frozen=True)
class Labels:
    """The depth data with predicted labels (:mod:`.segmenter`) and its fingerprint
    (:func:`labels_fingerprint`)."""

    data: str
    fingerprint: str


def labels_fingerprint(data_fingerprint: str, digest: str) -> str:
    """The fingerprint of the labels overlay: the depth data's and the labels' digest
    (:func:`..train.labels.labels_digest` of its ``semantic/``), so a run on it is stamped by
    both; a worker recomputes it to check it sees the client's labels."""
    return hashlib.sha256(f"{data_fingerprint} {digest}".encode()).hexdigest()


@dataclass(frozen=True)
class Job:
    """What one run needs: the study's setting, the data, the root of the study folder."""

    study: Study
    opts: StudyOptions
    data: str
    root: Path
    fingerprint: str
    echo: Echo
    labels: Labels | None = None  # seg: predicted


def job_for(job: Job, run: RunSpec) -> Job:
    """The job as ``run`` sees it: a gray+seg run on predicted labels reads the overlay folder."""
    if run.input is not Inputs.GRAY_SEG or job.study.seg_of(run) != "predicted":
        return job
    if job.labels is None:
        raise ModelError(
            f"run '{run.name}' asks for predicted labels, but the study has no segmenter",
            Location(job.study.name),
            hint="give the study file a segmenter: block and pass --seg-data",
        )
    return replace(job, data=job.labels.data, fingerprint=job.labels.fingerprint)


def _config(
    job: Job,
    specs: list[str],
    run: RunSpec,
    folder: Path,
    seed: int,
    init: str | None,
    epochs: int | None = None,
) -> TrainConfig:
    settings = job.study.train.overridden(epochs=epochs or job.opts.epochs, limit=job.opts.limit)
    return TrainConfig.model_validate(
        {
            **settings.model_dump(),
            "data": job.data,
            "out": str(folder),
            "model": list(specs),
            "input": run.input,
            "target": run.target,
            "seed": seed,
            "device": job.opts.device,
            "threads": job.opts.threads,
            "init": init,
        }
    )


def read_eval(done: Path) -> dict[str, Any]:
    """An ``eval.json``'s content, to validate (a located DataError if it is not JSON)."""
    with done.open("rb") as handle:
        raw = handle.read(MAX_EVAL_BYTES + 1)
    try:
        data = json.loads(raw.decode("utf-8")) if len(raw) <= MAX_EVAL_BYTES else None
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        data = None
    if not isinstance(data, dict):
        raise DataError(
            "the run's eval.json is damaged",
            Location(str(done)),
            hint="delete it; the run is then evaluated again",
        )
    return data


def _recorded_stamp(folder: Path) -> Stamp | None:
    """The stamp of what the folder holds: from eval.json, else from last.pt's config."""
    done = folder / "eval.json"
    if done.is_file():
        return recorded_stamp(read_eval(done))
    if (folder / "last.pt").is_file():
        ckpt = checkpoint.load(folder / "last.pt")
        return stamp_of(ckpt.config, ckpt.source_sha256, UNCHANGED)
    return None


def check_reuse(job: Job, folder: Path, stamp: Stamp, data: str | None = None) -> None:
    """Refuse (or, with --rerun-changed, set aside) a folder whose run differs from ``stamp``;
    ``data``: the folder the run trains on (default the study's, ``job.data``)."""
    old = _recorded_stamp(folder)
    if old is None:
        return
    if old.data == UNCHANGED:  # an interrupted run: the data it started on
        started = recorded(folder)
        same = started is None or started == data_fingerprint(data or job.data)
        old = old.model_copy(update={"data": stamp.data if same else "(changed while interrupted)"})
    changes = stamp_changes(old, stamp)
    if not changes:
        return
    what = "; ".join(changes)[:600]
    if not job.opts.rerun_changed:
        raise ModelError(
            f"this run was made with other settings than the study asks now: {what}",
            Location(str(folder)),
            hint="pass --rerun-changed to train it again (the old folder is kept as .stale), "
            "or restore the study's settings",
        )
    stale = folder.with_name(folder.name + ".stale")
    shutil.rmtree(stale, ignore_errors=True)
    folder.rename(stale)
    job.echo(f"{folder}: changed ({what}); training it again (old run in {stale.name})")


def _warm_digest(init: str | None) -> str | None:
    """A warm start computes from its parts: the sha256 of what its init file derives from
    (:class:`.InitKey`, in the record beside it), for its stamp; None without a warm start."""
    if init is None:
        return None
    derived = _read_key(Path(init).with_suffix(".json"))
    key = json.dumps(None if derived is None else derived.model_dump(), sort_keys=True)
    return hashlib.sha256(key.encode()).hexdigest()


def train_and_eval(
    job: Job,
    specs: list[str],
    run: RunSpec,
    folder: Path,
    seed: int,
    init: str | None = None,
    epochs: int | None = None,
) -> SeedResult:
    """One training run (reused when finished and unchanged, resumed when interrupted) and its
    evaluation against every truth, per image; ``epochs`` overrides the study's."""
    job = job_for(job, run)
    cfg = _config(job, specs, run, folder, seed, init, epochs)
    plan = plan_for(tuple(specs), run.input.channels)
    stamp = stamp_of(cfg, plan.source_sha256, job.fingerprint, _warm_digest(init))
    check_reuse(job, folder, stamp)
    done = folder / "eval.json"
    if done.is_file():
        job.echo(f"{folder}: finished, unchanged, reused")
        return SeedResult.model_validate(read_eval(done))
    resume = (folder / "last.pt").is_file()
    job.echo(
        f"{folder}: {'resuming' if resume else 'training'} ({run.input} -> {run.target}, "
        f"seed {seed}, {cfg.epochs} epochs)"
    )
    train_run(cfg, run.input.channels, resume, job.echo, plan=plan)
    loaded = load_for_inference([str(folder / "best.pt")])
    last = checkpoint.load(folder / "last.pt")
    history = last.history
    evals = {
        t: evaluate_model(loaded.model, job.data, inputs=run.input, size=loaded.size, truth=t)
        for t in TRUTHS
    }
    training = Training(
        dir=folder.relative_to(job.root).as_posix(),
        history=history,
        train_seconds=sum(r.seconds for r in history),
        samples_per_s=statistics.median(r.samples_per_s for r in history),
        converged=last.converged,
        best_epoch=last.best_epoch,
        epochs=cfg.epochs,
        samples=train_samples(job.data, cfg),
        stamp=stamp,
    )
    result = SeedResult(
        eval={t: e.metrics for t, e in evals.items()},
        per_image={t: e.per_image for t, e in evals.items()},
        training=training,
    )
    write_atomic(done, json.dumps(result.model_dump(mode="json"), sort_keys=True) + "\n")
    return result


def train_together(
    job: Job, specs: list[str], run: RunSpec, home: Path, seeds: tuple[int, ...]
) -> None:
    """Train the seeds of an arm that have no evaluation yet in one pass, as ``spdnnc train
    --seeds`` does (each in ``home/seed<k>``, exactly as trained alone); :func:`train_and_eval`
    then finds each trained and evaluates it. Fewer than two such seeds: nothing to share."""
    job = job_for(job, run)
    plan = plan_for(tuple(specs), run.input.channels)
    pending = []
    for seed in seeds:
        folder = home / f"seed{seed}"
        cfg = _config(job, specs, run, folder, seed, None)
        check_reuse(job, folder, stamp_of(cfg, plan.source_sha256, job.fingerprint))
        if not (folder / "eval.json").is_file():
            pending.append(seed)
    if len(pending) < 2:
        return
    listed = ",".join(map(str, pending))
    job.echo(f"{home}: training seeds {listed} together ({run.input} -> {run.target})")
    base = _config(job, specs, run, home, pending[0], None)
    train_seeds(base, pending, run.input.channels, True, job.echo, plan=plan)


def train_samples(data: str, cfg: TrainConfig) -> int:
    """Training samples per epoch."""
    count = len(open_source(Path(data)).names("train"))
    return min(count, cfg.limit) if cfg.limit else count


def method_of(
    study: Study,
    run: RunSpec,
    kind: str,
    seeds: dict[str, SeedResult],
    specs: list[str],
    label: str | None = None,
) -> Method:
    """A trained method: its seeds and its cost (parameters, FLOPs per sample)."""
    params, flops = network_cost(specs, run.input.channels)
    return Method(
        label=label or run.title,
        kind=kind,
        input=run.input.value,
        seg=study.seg_of(run) if run.input is Inputs.GRAY_SEG else None,
        target=run.target.value,
        parameters=params,
        flops=flops,
        seeds=seeds,
    )


def init_key(specs: list[str], channels: int, parts: dict[str, str]) -> InitKey:
    """What a warm start's ``init.pt`` derives from: the sha256 of every spec file and of every
    part's checkpoint, and the input channels."""

    hashes = {name: file_sha256(path) for name, path in sorted(parts.items())}
    return InitKey(specs=[file_sha256(s) for s in specs], channels=channels, parts=hashes)


def inherit_init(specs: list[str], run: RunSpec, parts: dict[str, str], init: Path) -> str:
    """``init.pt`` for the merged model from the parts' best checkpoints, made again whenever
    what it derives from (:func:`init_key`, kept in ``init-*.json`` beside it) changed."""
    key = init_key(specs, run.input.channels, parts)
    record = init.with_suffix(".json")
    if not init.is_file() or _read_key(record) != key:
        init.parent.mkdir(parents=True, exist_ok=True)
        write_init(inherit(specs, parts, run.input.channels), parts, str(init))
        write_atomic(record, InitRecord(derived_from=key).text())
    return str(init)


def _read_key(record: Path) -> InitKey | None:
    """The key an init file's record holds (None when it has none or cannot be read)."""
    try:
        raw = read_bounded(record, 1 << 20, "init record")
        return InitRecord.model_validate(parse_json(raw, "init record", str(record))).derived_from
    except (SpdnnError, ValidationError):
        return None


def parts_of(
    job: Job, specs: dict[str, str], run: RunSpec, home: Path, seed: int
) -> dict[str, SeedResult]:
    """Each spec trained alone (keyed by its ``name:``) in ``run``'s setting."""
    return {
        name: train_and_eval(job, [spec], run, home / name / f"seed{seed}", seed)
        for name, spec in specs.items()
    }


def warm_seed(
    job: Job,
    specs: dict[str, str],
    run: RunSpec,
    parts: dict[str, SeedResult],
    folder: Path,
    seed: int,
) -> SeedResult:
    """The merged model warm-started from one seed's trained parts."""
    paths = {
        name: str(job.root / r.training.dir / "best.pt")
        for name, r in parts.items()
        if r.training is not None
    }
    init = inherit_init(list(specs.values()), run, paths, folder / f"init-seed{seed}.pt")
    return train_and_eval(job, list(specs.values()), run, folder / f"seed{seed}", seed, init)
