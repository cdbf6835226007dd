"""``seg: predicted``: the study's segmentation model and the labels it predicts for the depth data.

The segmenter (a spec with one linear output filter per class, ``spdnnc train --task
segmentation``) is trained on a *second* data folder (``--seg-data``) whose scenes are disjoint
from the depth data's: no image of one folder is byte-identical to an image of the other
(:func:`check_disjoint`), and the folders differ. Its ``best.pt`` then predicts a class-id map
for every image of the depth data (all splits: the gray+seg runs train, validate and test on
predicted labels alike). The maps are written as 8-bit PNGs at each image's own size (nearest
neighbour) into ``OUT/runs/segmenter/data/semantic/``; the other entries of that folder are links to
the depth data folder's, so the data layer reads that folder as the depth data with predicted
labels in place of the renderer's. Nothing is written through those links: the labels' record is
``OUT/runs/segmenter/labels.json``, beside the folder (a ``labels.json`` of the user's data stays
theirs). Its mIoU is measured on its own test split and, against the
renderer's labels, on each split of the depth data. The overlay, its record and the scores are
:mod:`..train.labels`'s, which ``spdnnc data labels`` writes with too.
"""

from __future__ import annotations

import hashlib
import json
import statistics
from pathlib import Path

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict

from ...errors import DataError, Location
from ...fileio import write_atomic
from ...spec import parse_spec
from ..data.choices import Split
from ..data.classes import NUM_CLASSES
from ..data.fingerprint import data_fingerprint
from ..data.inputs import Inputs
from ..data.sources import open_source
from ..model import checkpoint
from ..model.config import TrainConfig
from ..model.load import load_for_inference
from ..model.records import Scores
from ..train import labels
from ..train.run import train_run
from .measures import data_info, network_cost, plan_for
from .results import SegmenterInfo, Training
from .runs import Job, Labels, check_reuse, labels_fingerprint, read_eval, train_samples
from .stamp import stamp_of
from .studyfile import Study

FOLDER = "runs/segmenter"  # the segmenter's run (run/) and the overlay data folder (data/)
MAX_IMAGE_BYTES = 64 << 20


def _image_digests(data: str) -> dict[str, str]:
    """sha256 of every left image of a data folder, by digest -> sample name."""
    source = open_source(Path(data))
    out = {}
    for name, sample in source.samples.items():
        with Path(sample.left).open("rb") as handle:
            out[hashlib.sha256(handle.read(MAX_IMAGE_BYTES)).hexdigest()] = name
    return out


def check_disjoint(data: str, seg_data: str) -> None:
    """DataError unless the two folders differ and share no left image (byte for byte)."""
    where = Location(str(seg_data))
    if Path(seg_data).resolve() == Path(data).resolve():
        hint = "render other scenes: spdnnc data synth --seed <another seed>"
        raise DataError("--seg-data is the depth data folder itself", where, hint=hint)
    shared = set(_image_digests(data)) & set(digests := _image_digests(seg_data))
    if shared:
        example = digests[sorted(shared)[0]]
        raise DataError(
            f"--seg-data shares {len(shared)} image(s) with the depth data (e.g. {example[:80]})",
            where,
            hint="the segmenter must be trained on scenes disjoint from the depth data's; scene "
            "i of spdnnc data synth is drawn from seed + i, so pick a --seed at least the depth "
            "data's seed plus its --count",
        )


def _config(job: Job, study: Study, base: Path, seg_data: str) -> TrainConfig:
    assert study.segmenter is not None
    settings = study.train.overridden(
        epochs=study.segmenter.epochs or job.opts.epochs, limit=job.opts.limit
    )
    return TrainConfig.model_validate(
        {
            **settings.model_dump(),
            "data": seg_data,
            "out": str(job.root / FOLDER / "run"),
            "model": [str(base / study.segmenter.spec)],
            "task": "segmentation",
            "input": "gray",
            "target": "exact",
            "seed": (job.opts.seeds or study.seeds)[0],
            "device": job.opts.device,
            "threads": job.opts.threads,
        }
    )


def train_segmenter(job: Job, study: Study, base: Path, seg_data: str) -> Training:
    """The segmenter's run under ``OUT/runs/segmenter/run/`` (reused when finished and
    unchanged)."""
    cfg = _config(job, study, base, seg_data)
    folder = Path(cfg.out)
    plan = plan_for(tuple(cfg.model), 1)
    stamp = stamp_of(cfg, plan.source_sha256, data_fingerprint(seg_data))
    check_reuse(job, folder, stamp, seg_data)
    done = folder / "eval.json"
    if done.is_file():
        job.echo(f"{folder}: finished, unchanged, reused")
        return SegmenterEval.model_validate(read_eval(done)).training
    resume = (folder / "last.pt").is_file()
    job.echo(
        f"{folder}: {'resuming' if resume else 'training'} the segmenter ({cfg.epochs} epochs)"
    )
    train_run(cfg, 1, resume, job.echo, plan=plan)
    last = checkpoint.load(folder / "last.pt")
    training = Training(
        dir=folder.relative_to(job.root).as_posix(),
        history=last.history,
        train_seconds=sum(r.seconds for r in last.history),
        samples_per_s=statistics.median(r.samples_per_s for r in last.history),
        converged=last.converged,
        best_epoch=last.best_epoch,
        epochs=cfg.epochs,
        samples=train_samples(seg_data, cfg),
        stamp=stamp,
    )
    write_atomic(done, json.dumps(SegmenterEval(training=training).model_dump(mode="json")) + "\n")
    return training


def own_test_scores(
    model: torch.nn.Module, seg_data: str, size: tuple[int, int]
) -> dict[str, float | None] | None:
    """Per-class IoU, mIoU and pixel accuracy on the segmenter's own test split."""
    matrix = np.zeros((NUM_CLASSES, NUM_CLASSES), np.int64)
    source = open_source(Path(seg_data))
    for name, pred, _ in labels.predictions(model, source, source.names("test"), size):
        labels.add_pixels(matrix, pred, labels.truth(source, name, size))
    return labels.matrix_scores(matrix)


class SegmenterEval(BaseModel):
    """The segmenter's ``eval.json``: its training (scored apart, in :class:`.SegmenterInfo`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    training: Training


def write_labels(
    job: Job, model: torch.nn.Module, size: tuple[int, int], key: str
) -> tuple[Labels, dict[Split, Scores | None]]:
    """The overlay folder with predicted labels for every image of the depth data (reused when
    ``key``, the segmenter's and data's identity, is unchanged) and the labels' scores against
    the renderer's per split."""
    overlay = job.root / FOLDER / "data"
    record = job.root / FOLDER / "labels.json"  # beside the overlay: never through its links
    done, _ = labels.write_labels(job.data, overlay, record, model, size, key, job.echo)
    return Labels(str(overlay), labels_fingerprint(job.fingerprint, done.digest)), done.scores


def run_segmenter(job: Job, base: Path, seg_data: str) -> tuple[SegmenterInfo, Labels]:
    """Train (or reuse) the segmenter, score it, write the depth data's predicted labels."""
    study = job.study
    assert study.segmenter is not None
    check_disjoint(job.data, seg_data)
    training = train_segmenter(job, study, base, seg_data)
    best = job.root / training.dir / "best.pt"
    loaded = load_for_inference([str(best)])
    key = labels.labels_key(best, job.fingerprint)
    predicted, scores = write_labels(job, loaded.model, loaded.size, key)
    spec = str(base / study.segmenter.spec)
    params, flops = network_cost([spec], Inputs.GRAY.channels)
    folder = data_info(seg_data, loaded.size, "")
    info = SegmenterInfo(
        label=parse_spec(Path(spec).read_text(encoding="utf-8"), spec).name,
        data=folder.name,
        train=folder.train,
        val=folder.val,
        test=folder.test,
        parameters=params,
        flops=flops,
        training=training,
        own_test=own_test_scores(loaded.model, seg_data, loaded.size),
        depth_data=scores,
    )
    return info, predicted
