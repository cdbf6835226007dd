"""``spdnnc train`` as a function: prepare the run folder, train epoch by epoch, write its files.

Files of a run folder RUN: ``config.json`` (the :class:`TrainConfig`, the precision and device
actually used, the model's origin and hash, and the run's status: epochs, best epoch,
converged), ``best.pt`` and ``last.pt`` (:mod:`checkpoint`), ``log.csv`` and ``loss.png``
(rewritten from the checkpoint's history, so a resume never repeats or loses a row) and
``steps.jsonl`` (one JSON line per logged step), ``data.json`` (the data folder's fingerprint
when the run started; a resume on other data is refused).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import torch

from ...errors import Location, ModelError, SpdnnError, printable
from ...fileio import (
    not_a_folder,
    output_target,
    refuse_aliases,
)
from ..data.fingerprint import check_data, record_data
from ..lock import folder_lock
from ..model import checkpoint
from ..model.build import parameter_count
from ..model.config import Schedule, TrainConfig
from ..model.plan import ModelPlan, resolve
from ..model.records import EpochRow, RunRecord, RunStatus
from ..progress import Progress
from .distributed import Dist, setup, teardown
from .logs import StepLog, write_logs
from .trainer import Trainer

Echo = Callable[[str], None]
RUN_FILES = ("config.json", "best.pt", "last.pt", "log.csv", "loss.png", "steps.jsonl", "data.json")


def write_config(trainer: Trainer) -> None:
    """config.json: the settings, what was actually used, and the run's status."""
    plan = trainer.plan
    status = RunStatus(
        epochs_trained=trainer.epoch,
        best_epoch=trainer.best_epoch,
        best_val_loss=trainer.best if trainer.epoch else None,
        converged=trainer.converged,
    )
    record = RunRecord(
        **dict(trainer.cfg),
        settings=trainer.settings,
        precision_used=trainer.precision,
        device_used=str(trainer.dist.device),
        processes=trainer.dist.world,
        model_origin=plan.origin,
        source_sha256=plan.source_sha256,
        spec_yaml=plan.spec_yaml,
        parameters=parameter_count(trainer.model),
        torch=torch.__version__,
        status=status,
    )
    record.write(Path(trainer.cfg.out))


def save(trainer: Trainer, improved: bool) -> None:
    """best.pt (when improved), then last.pt, then the logs: any kill leaves a resumable state."""
    if not trainer.dist.is_main:
        return
    state = trainer.state()
    run = trainer.run
    if improved:
        checkpoint.save(run / "best.pt", state)
    checkpoint.save(run / "last.pt", state)
    write_logs(run, trainer.history)
    write_config(trainer)


def resumable(path: Path) -> checkpoint.Checkpoint:
    """last.pt, with the losses of every epoch that a resume reads (convergence, the plot)."""
    ckpt = checkpoint.load(path)
    for row in ckpt.history:
        missing = [key for key in ("train_loss", "val_loss") if getattr(row, key) is None]
        if missing:
            raise ModelError(
                f"the checkpoint's 'history' row of epoch {row.epoch} has no {missing[0]}",
                Location(str(path)),
                hint="the file is damaged or was not written by spdnnc train",
            )
    return ckpt


def _stale_status(trainer: Trainer) -> bool:
    """Whether config.json's status misses epochs of last.pt (or cannot be read)."""
    try:
        return RunRecord.read(Path(trainer.cfg.out)).status.epochs_trained != trainer.epoch
    except SpdnnError:
        return True


def epoch_line(row: EpochRow, epochs: int) -> str:
    """The one summary line printed per epoch."""
    if row.segmentation:
        scores = f"mIoU {row.val_miou:.3f}  accuracy {row.val_accuracy:.3f}"
    else:
        scores = f"PSNR {row.val_psnr:.2f} dB  RMSE {row.val_rmse:.4f}"
    return (
        f"epoch {row.epoch}/{epochs}  train {row.train_loss:.5f}  val {row.val_loss:.5f}"
        f"  {scores}  lr {row.lr:.2e}  "
        f"{row.samples_per_s:.1f} samples/s  {row.seconds:.0f} s"
        + ("  (converged)" if row.converged else "")
    )


def fit(trainer: Trainer, echo: Echo) -> EpochRow | None:
    """Train until the last epoch or early stopping; returns the last history row."""
    dist = trainer.dist
    run_start, start_epoch = time.perf_counter(), trainer.epoch
    log = StepLog(trainer.run, trainer.step, trainer.settings.tensorboard, dist.is_main)
    try:
        return _epochs(trainer, log, echo, run_start, start_epoch)
    finally:
        log.close()


def _epochs(
    trainer: Trainer, log: StepLog, echo: Echo, run_start: float, start_epoch: int
) -> EpochRow | None:
    epochs = trainer.settings.epochs

    def eta() -> float:
        elapsed = time.perf_counter() - run_start
        return elapsed / max(trainer.epoch - start_epoch, 1) * (epochs - trainer.epoch)

    while not trainer.finished:
        run_epoch(trainer, log, echo, eta)
        trainer.dist.barrier()
    return trainer.history[-1] if trainer.history else None


def run_epoch(trainer: Trainer, log: StepLog, echo: Echo, eta: Callable[[], float]) -> EpochRow:
    """Train one epoch, validate, checkpoint and log it, print its line (with ``eta()``, the
    seconds left, asked after the epoch); returns its row."""
    dist, epochs = trainer.dist, trainer.settings.epochs
    start = time.perf_counter()
    desc = f"epoch {trainer.epoch + 1}/{epochs}"
    bar = Progress(len(trainer.train_set), desc, dist.is_main, echo, span=" in the epoch")
    try:
        train_loss = trainer.train_epoch(bar, log)
    finally:
        bar.close()
    row = trainer.end_epoch(train_loss, time.perf_counter() - start)
    save(trainer, trainer.improved)
    log.epoch(row, trainer.examples)
    if dist.is_main:
        left = eta()
        echo(epoch_line(row, epochs) + (f"  ETA {left / 60:.1f} min" if left > 0 else ""))
        if trainer.finished and trainer.epoch < epochs:
            echo(
                f"early stop: validation improved < 1 % over the last "
                f"{trainer.settings.patience} epochs"
            )
    return row


def prepare_folder(run: Path, resume: bool, echo: Echo) -> bool:
    """Refuse to overwrite a run; returns whether to resume.

    A folder with ``config.json`` but no ``last.pt`` is a run that died before its first
    epoch: it is started again (with or without ``--resume``), nothing to delete by hand.
    """
    last, config = run / "last.pt", run / "config.json"
    if run.is_dir():  # every output checked now, not after the first epoch's training
        for name in RUN_FILES:
            output_target(run / name)
    if resume and not last.is_file():
        if config.is_file():
            echo(f"{printable(str(run))}: the run died before its first epoch; starting it again")
            return False
        raise ModelError(
            "there is no run to resume here (no last.pt)",
            Location(str(run)),
            hint="start it without --resume",
        )
    if not resume and last.is_file():
        raise ModelError(
            "this folder already holds a training run",
            Location(str(run)),
            hint="continue it with --resume, or choose another --out",
        )
    if not resume and config.is_file():
        echo(f"{printable(str(run))}: the run died before its first epoch; starting it again")
    try:
        run.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ModelError(
            f"cannot create the run folder: {not_a_folder(run, exc)}", Location(str(run))
        ) from None
    return resume


def plan_model(cfg: TrainConfig, input_channels: int | None) -> ModelPlan:
    """The run's model: spec files merged with the channels ``--input`` gives, or a model.py."""
    specs = all(m.endswith((".yaml", ".yml")) for m in cfg.model)
    channels = input_channels if input_channels is not None or not specs else cfg.input.channels
    return resolve(cfg.model, channels)


def train_run(
    cfg: TrainConfig,
    input_channels: int | None,
    resume: bool,
    echo: Echo,
    plan: ModelPlan | None = None,
) -> EpochRow | None:
    """The whole ``spdnnc train``: plan the model, prepare the run, train, checkpoint."""
    dist = setup(cfg.device.value)
    held = ExitStack()  # one writer per run folder (rank 0 holds it for every rank)
    try:
        trainer = open_run(cfg, input_channels, plan, dist, resume, echo, held)
        if trainer.finished:
            return trainer.history[-1] if trainer.history else None
        last = fit(trainer, echo)
        if dist.is_main:
            echo(done_line(trainer))
        return last
    finally:
        held.close()
        teardown(dist)


def open_run(
    cfg: TrainConfig,
    input_channels: int | None,
    plan: ModelPlan | None,
    dist: Dist,
    resume: bool,
    echo: Echo,
    held: ExitStack,
) -> Trainer:
    """The run folder prepared (never one of its inputs; its lock joins ``held``), then the
    model planned (unless ``plan`` is given) and its trainer made, restored from ``last.pt``
    when resuming, the folder's files brought up to date and the run's first line printed (a
    finished run: the line that says so)."""
    run = Path(cfg.out)
    if dist.is_main:  # never into (or over) what it reads; one writer at a time
        refuse_aliases(run, [cfg.data, *cfg.model], "run folder")
        held.enter_context(folder_lock(run, "run folder"))
    quiet: Echo = lambda _text: None  # noqa: E731 - every rank decides, rank 0 speaks
    resume = prepare_folder(run, resume, echo if dist.is_main else quiet)
    if resume:  # by content: another folder of the same path, or one changed, is refused
        check_data(run, cfg.data)
    dist.barrier()
    trainer = Trainer(cfg, plan or plan_model(cfg, input_channels), dist)
    if resume:
        trainer.restore(resumable(run / "last.pt"), str(run / "last.pt"))
        if dist.is_main:  # a kill after last.pt left them one epoch short
            write_logs(run, trainer.history)
            if _stale_status(trainer):
                write_config(trainer)
        if trainer.finished:
            echo(_finished_line(trainer))
            return trainer
    elif dist.is_main:
        write_config(trainer)
        record_data(run, cfg.data)
    if dist.is_main:
        echo(_start_line(trainer, resume))
    return trainer


def done_line(trainer: Trainer) -> str:
    """The line that ends a run."""
    shown = printable(str(trainer.run))  # a newline in --out stays on the line
    return (
        f"done: {shown}/last.pt, best validation loss {trainer.best:.5f} (epoch "
        f"{trainer.best_epoch}) in {shown}/best.pt"
    )


def _finished_line(trainer: Trainer) -> str:
    run, epochs = printable(str(trainer.run)), trainer.epoch
    counted = f"{epochs} epoch{'s' if epochs != 1 else ''}"
    if trainer.settings.schedule in (Schedule.CONSTANT, Schedule.PLATEAU):
        more = "pass --patience 0 and a larger --epochs to train on"
        extend = "pass a larger --epochs to extend it"
    else:  # the cosine and one-cycle schedules are fixed by the run's length
        more = extend = (
            f"train on from it in a new run: --init {run}/best.pt --out NEW_RUN --epochs N "
            f"(the {trainer.settings.schedule.value} schedule is fixed by the run's length)"
        )
    if trainer.converged and trainer.settings.patience:
        return f"{run} converged after {counted} already (early stop); {more}"
    return f"{run} has trained {counted} already; {extend}"


def _start_line(trainer: Trainer, resume: bool) -> str:
    dist, s = trainer.dist, trainer.settings
    where = f"{dist.world} processes" if dist.active else str(dist.device)
    return (
        f"model {trainer.plan.origin}: {parameter_count(trainer.model):,} parameters, input "
        f"{trainer.cfg.input.channels}x{trainer.size[0]}x{trainer.size[1]}; "
        f"{len(trainer.train_set)} training / {len(trainer.val_set)} validation samples; "
        f"{where}, {trainer.precision.value}; recipe {s.recipe.value} "
        f"({_value(s.optimizer)} lr {s.lr:g}, {_value(s.schedule)}, augment {_value(s.augment)})"
        + (f"; resuming after epoch {trainer.epoch}" if resume else "")
    )


def _value(member: Any) -> str:
    return str(getattr(member, "value", member))
