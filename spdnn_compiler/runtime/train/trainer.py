"""The training loop: the recipe's loss, optimizer and schedule, validation every epoch.

One process, or several under ``torchrun`` (DistributedDataParallel: gloo on CPU, NCCL on GPUs;
rank 0 logs and writes checkpoints). Batches come whole from the dataset's cached arrays
(:meth:`DepthDataset.batch`), channels-last, under bf16 autocast where the CPU or GPU is fast
at it. Every epoch ends with ``RUN/best.pt`` (when validation improved), then ``RUN/last.pt``,
then ``RUN/log.csv`` and ``RUN/loss.png``, each written atomically and in that order, so a
kill at any point leaves a state that ``--resume`` completes; the checkpoint holds every RNG
state, so a resumed run ends with the same weights, bit for bit, as one never interrupted (CPU).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import torch
from torch import nn

from ...errors import Location, ModelError, clip
from ..data.classes import NUM_CLASSES
from ..data.inputs import Inputs
from ..model import checkpoint
from ..model.build import check_io, instantiate, model_input_shape, parameter_count
from ..model.checkpoint import Checkpoint
from ..model.config import Task, TrainConfig, resume_conflicts
from ..model.device import resolve_precision
from ..model.load import load_weights
from ..model.plan import ModelPlan
from ..model.records import EpochRow
from . import interrupt, validation
from . import segmentation as seg
from .batches import CHANNELS_LAST, datasets, epoch_batches, loader, tensors
from .distributed import Dist, reduce_sum
from .logs import STEP_EVERY, StepLog
from .losses import depth_loss
from .recipe import autocast, lr_at, lr_level, make_optimizer, run_convergence
from .warmstart import initial_weights


class Trainer:
    """One run: model, optimizer, data and the state that a checkpoint restores."""

    def __init__(self, cfg: TrainConfig, plan: ModelPlan, dist: Dist) -> None:
        self.cfg, self.plan, self.dist = cfg, plan, dist
        self.settings = cfg.resolved()
        self.run = Path(cfg.out)
        torch.manual_seed(cfg.seed)  # the same initial weights on every rank
        self.model = instantiate(plan)
        shape = model_input_shape(self.model)
        self.size = (shape[1], shape[2])
        self._check_channels(shape[0])
        if cfg.init:  # warm start; a resume overwrites it with the checkpoint
            self.model.load_state_dict(initial_weights(cfg.init, plan.source_sha256))
        outputs = NUM_CLASSES if cfg.task is Task.SEGMENTATION else 1
        check_io(self.model, cfg.input.channels, self.size, plan.origin, outputs)
        self.precision = resolve_precision(self.settings.precision, dist.device)
        self.model.to(dist.device)
        self.model.to(memory_format=CHANNELS_LAST)  # type: ignore[call-overload]
        self.optimizer = make_optimizer(self.model, self.settings)
        if dist.is_main:  # rank 0 builds the cache; the others then open it
            self.train_set, self.val_set = datasets(cfg, self.size)
        dist.barrier()
        if not dist.is_main:
            self.train_set, self.val_set = datasets(cfg, self.size)
        per_rank = math.ceil(len(self.train_set) / dist.world)
        self.steps_per_epoch = math.ceil(per_rank / self.settings.batch_size)
        self.epoch, self.step, self.best, self.best_epoch = 0, 0, math.inf, 0
        self.converged = False
        self.examples: torch.Tensor | None = None  # (B,1,H,2W) of the last validation
        self.history: list[EpochRow] = []
        self.improved = False  # whether the last epoch improved the best validation loss
        self.net: nn.Module = dist.wrap(self.model)
        if self.settings.compile:
            self.net = torch.compile(self.net)  # type: ignore[assignment]

    def _check_channels(self, channels: int) -> None:
        if self.cfg.task is Task.SEGMENTATION and self.cfg.input is not Inputs.GRAY:
            raise ModelError(
                "a segmentation model sees the gray image only", hint="drop --input gray+seg"
            )
        want = self.cfg.input.channels
        if channels != want:
            raise ModelError(
                f"the model takes {channels} input channel(s) but --input {self.cfg.input.value} "
                f"gives {want}",
                Location(self.plan.origin),
                hint="merge with --input-channels 2 for gray+seg, or pass --input "
                + ("gray+seg" if channels == 2 else "gray"),
            )

    @property
    def total_steps(self) -> int:
        """Optimizer steps of the whole run (the schedule's length)."""
        return self.steps_per_epoch * self.settings.epochs

    def state(self) -> Checkpoint:
        """The checkpoint's content."""
        return Checkpoint(
            config=self.cfg,
            model=self.model.state_dict(),
            source_sha256=self.plan.source_sha256,
            spec_yaml=self.plan.spec_yaml,
            model_file=self.plan.module_file,
            optimizer=self.optimizer.state_dict(),
            epoch=self.epoch,
            step=self.step,
            best_val_loss=self.best,
            best_epoch=self.best_epoch,
            history=self.history,
            rng=checkpoint.rng_state(),
            parameters=parameter_count(self.model),
            converged=self.converged,
        )

    def restore(self, ckpt: Checkpoint, where: str) -> None:
        """Continue from a checkpoint of the same run."""
        if ckpt.source_sha256 != self.plan.source_sha256:
            raise ModelError(
                "the checkpoint is of another model than the one given",
                Location(where),
                hint="resume with the MODEL the run started with",
            )
        if Path(ckpt.config.data).resolve() != Path(self.cfg.data).resolve():
            raise ModelError(
                f"the run was trained on {ckpt.config.data}, not {self.cfg.data}",
                Location(where),
                hint="resume with the same --data folder",
            )
        changed = resume_conflicts(ckpt.config, self.cfg)
        if changed:
            old = ckpt.config.resolved()
            was = ", ".join(f"--{k.replace('_', '-')} {_shown(getattr(old, k))}" for k in changed)
            hint = (
                "resume with the same settings (only --epochs under a constant or plateau "
                "schedule, --patience, --workers, --threads, --device, --compile and --cache may "
                "change)"
            )
            if changed == ["epochs"]:  # the schedule's length: a new run from these weights
                hint = (
                    f"the {_shown(old.schedule)} schedule is fixed by the run's length; to train "
                    f"on, start a new run from its weights: --init {Path(where).parent / 'best.pt'}"
                    f" --out NEW_RUN --epochs {self.cfg.epochs} (or resume with --epochs "
                    f"{old.epochs})"
                )
            raise ModelError(f"the run was started with {was}", Location(where), hint=hint)
        load_weights(self.model, ckpt, where)
        if ckpt.optimizer is None or ckpt.rng is None:
            raise ModelError("the checkpoint has no optimizer or RNG state", Location(where))
        try:
            self.optimizer.load_state_dict(ckpt.optimizer)
            checkpoint.set_rng_state(ckpt.rng)
        except (ValueError, KeyError, TypeError, RuntimeError, IndexError) as exc:
            raise ModelError(
                f"the checkpoint's optimizer or RNG state is damaged: {str(exc)[:200]}",
                Location(where),
            ) from None
        self.epoch, self.step = ckpt.epoch, ckpt.step
        self.best, self.best_epoch = ckpt.best_val_loss, ckpt.best_epoch
        self.history, self.converged = list(ckpt.history), ckpt.converged

    def train_epoch(self, bar: Any, log: StepLog | None = None) -> float:
        """One pass over the training set; returns the mean training loss."""
        s, dist = self.settings, self.dist
        self.net.train()
        batches = epoch_batches(
            len(self.train_set), s.batch_size, self.cfg.seed, self.epoch, dist, shuffle=True
        )
        total = torch.zeros((), dtype=torch.float64, device=dist.device)
        count, start, level = 0, time.perf_counter(), self.plateau_level
        for batch in loader(self.train_set, batches, self.epoch, self.cfg, dist):
            interrupt.check()
            x, target, tvalid, _, _ = tensors(batch, dist.device)
            lr = lr_at(self.step, self.total_steps, self.steps_per_epoch, s, level)
            for group in self.optimizer.param_groups:
                group["lr"] = lr
            if self.cfg.task is Task.SEGMENTATION:
                x, target = seg.split_input(x)
            with autocast(self.precision, dist.device):
                pred = self.net(x)
            if self.cfg.task is Task.SEGMENTATION:
                loss = seg.loss(pred, target)
            else:
                loss = depth_loss(s.loss, pred.float(), target, tvalid)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if s.clip_grad:
                torch.nn.utils.clip_grad_norm_(self.model.parameters(), s.clip_grad)
            self.optimizer.step()
            self.step += 1
            total += loss.detach().double() * len(x)
            count += len(x)
            bar.update(len(x) * dist.world)
            if count == len(x) and self.epoch == 0:  # the very first step: a broken model fails now
                self._check_finite(float(loss.detach()), exact=True)
            if self.step % STEP_EVERY == 0:  # a host sync for the progress bar and the log
                mean = float(total) / count
                self._check_finite(mean)
                rate = count * dist.world / max(time.perf_counter() - start, 1e-9)
                if log is not None:
                    log.step(self.step, self.epoch + 1, mean, lr, rate)
                bar.set_postfix(
                    loss=f"{float(total) / count:.4f}", rate=f"{rate:.1f}/s", refresh=False
                )
        mean = float(reduce_sum(total, dist)) / max(count * dist.world, 1)
        self._check_finite(mean)
        return mean

    def _check_finite(self, value: float, exact: bool = False) -> None:
        if not math.isfinite(value):
            when = "at" if exact else "by"
            raise ModelError(
                f"the training loss became {value} {when} step {self.step} (epoch {self.epoch + 1})"
                "; stopped, the last good checkpoint is kept",
                Location(str(self.run / "last.pt")),
                hint="lower --lr, or check the data with spdnnc data stats",
            )

    def validate(self) -> dict[str, float]:
        """The task's validation metrics (``val_loss`` first)."""
        if self.cfg.task is Task.SEGMENTATION:
            return self.validate_segmentation()
        return self.validate_depth()

    def validate_segmentation(self) -> dict[str, float]:
        """Validation cross-entropy, mIoU and pixel accuracy (:mod:`.validation`)."""
        return validation.validate_segmentation(self)

    def validate_depth(self) -> dict[str, float]:
        """Validation loss, PSNR and RMSE against the truth (:mod:`.validation`)."""
        return validation.validate_depth(self)

    def end_epoch(self, train_loss: float, seconds: float) -> EpochRow:
        """Validate, record the epoch's row and the convergence state (and :attr:`improved`);
        returns the row."""
        val = self.validate()
        self.epoch += 1
        self.improved = val["val_loss"] < self.best
        if self.improved:
            self.best, self.best_epoch = val["val_loss"], self.epoch
        losses = [*self.val_losses, val["val_loss"]]
        level = self.plateau_level  # the level this epoch trained at
        state = run_convergence(losses, self.settings)
        self.converged = state.converged
        lr = lr_at(
            max(self.step - 1, 0), self.total_steps, self.steps_per_epoch, self.settings, level
        )
        row = EpochRow(
            epoch=self.epoch,
            step=self.step,
            train_loss=train_loss,
            **val,
            lr=lr,
            seconds=seconds,
            samples_per_s=len(self.train_set) / max(seconds, 1e-9),
            converged=state.converged,
        )
        self.history.append(row)
        return row

    @property
    def val_losses(self) -> list[float]:
        """The validation loss of every epoch in the history."""
        return [r.val_loss for r in self.history if r.val_loss is not None]

    @property
    def plateau_level(self) -> int:
        """The plateau schedule's lr divisions after the epochs in the history (0 otherwise)."""
        return lr_level(self.val_losses, self.settings)

    @property
    def finished(self) -> bool:
        """All epochs trained, or stopped early because validation stopped improving."""
        early = self.settings.patience > 0 and self.converged
        return self.epoch >= self.settings.epochs or early


def _shown(value: object) -> str:
    """A setting as a user types it: an enum's value, a list space-separated, escaped."""
    if isinstance(value, (list, tuple)):
        return " ".join(_shown(v) for v in value)
    return clip(str(getattr(value, "value", value)), 200)
