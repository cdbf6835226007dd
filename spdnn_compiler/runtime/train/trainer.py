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
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset

from ...errors import Location, ModelError, clip
from ..data.camera import MAX_DEPTH
from ..data.classes import NUM_CLASSES
from ..data.dataset import DepthDataset
from ..data.inputs import Inputs
from ..model import checkpoint
from ..model.build import check_io, instantiate, model_input_shape, parameter_count
from ..model.checkpoint import Checkpoint
from ..model.config import Task, TrainConfig, resume_conflicts
from ..model.device import resolve_precision
from ..model.load import load_weights
from ..model.plan import ModelPlan
from . import interrupt
from . import segmentation as seg
from .distributed import Dist, reduce_sum
from .logs import STEP_EVERY, StepLog
from .losses import depth_loss
from .recipe import autocast, lr_at, lr_level, make_optimizer, run_convergence
from .warmstart import initial_weights

CHANNELS_LAST = torch.channels_last


def epoch_batches(
    n: int, batch: int, seed: int, epoch: int, dist: Dist, shuffle: bool
) -> list[list[int]]:
    """This rank's batches of one epoch: a (seed, epoch) permutation split across ranks."""
    if shuffle:
        generator = torch.Generator().manual_seed(seed + epoch)
        order = torch.randperm(n, generator=generator).tolist()
        order += order[: (-n) % dist.world]  # every rank takes as many steps
    else:
        order = list(range(n))
    mine = order[dist.rank :: dist.world]
    return [mine[i : i + batch] for i in range(0, len(mine), batch)]


class _Batches(Dataset[dict[str, Any]]):
    """Whole batches of one epoch as items, so DataLoader workers make batches, not samples."""

    def __init__(self, dataset: DepthDataset, batches: list[list[int]], epoch: int) -> None:
        self.dataset, self.batches, self.epoch = dataset, batches, epoch

    def __len__(self) -> int:
        return len(self.batches)

    def __getitem__(self, index: int) -> dict[str, Any]:
        return self.dataset.batch(self.batches[index], self.epoch)


def datasets(cfg: TrainConfig, size: tuple[int, int]) -> tuple[DepthDataset, DepthDataset]:
    """Training and validation sets at the model's input size (cached unless --no-cache)."""
    s = cfg.resolved()
    inputs = Inputs.GRAY_SEG if cfg.task is Task.SEGMENTATION else cfg.input  # ids as channel 2
    common: dict[str, Any] = {
        "inputs": inputs, "target": cfg.target.value, "size": size, "seed": cfg.seed,
        "cache": s.cache,
    }  # fmt: skip
    assert s.augment is not None
    train = DepthDataset(cfg.data, "train", augment=s.augment, limit=s.limit, **common)
    if not train.names:
        raise ModelError(
            "the training split is empty",
            Location(cfg.data),
            hint="make more samples: spdnnc data synth --count N",
        )
    val = DepthDataset(cfg.data, "val", **common)
    return train, val


def loader(dataset: DepthDataset, batches: list[list[int]], epoch: int, cfg: TrainConfig,
           dist: Dist) -> DataLoader[dict[str, Any]]:  # fmt: skip
    """Batches of one epoch, made in ``cfg.workers`` processes (0: in this one)."""
    return DataLoader(
        _Batches(dataset, batches, epoch),
        batch_size=None,
        num_workers=cfg.workers,
        pin_memory=dist.device.type == "cuda",
    )


def tensors(batch: dict[str, Any], device: torch.device) -> list[torch.Tensor]:
    """input (channels-last), target, target_valid, normalised truth, truth_valid on device."""
    x = batch["input"].to(device, non_blocking=True).contiguous(memory_format=CHANNELS_LAST)
    truth = (batch["depth"] / MAX_DEPTH).clamp(0, 1)
    rest = [batch["target"], batch["target_valid"], truth, batch["valid"]]
    return [x, *(t.to(device, non_blocking=True) for t in rest)]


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
        self.history: list[dict[str, Any]] = []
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
            raise ModelError(
                f"the run was started with {was}",
                Location(where),
                hint="resume with the same settings (only --epochs under a constant or plateau "
                "schedule, --patience, --workers, --threads, --device, --compile and --cache may "
                "change)",
            )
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
        batches = epoch_batches(len(self.train_set), s.batch_size, self.cfg.seed, self.epoch,
                                dist, shuffle=True)  # fmt: skip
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
                bar.set_postfix(loss=f"{float(total) / count:.4f}", rate=f"{rate:.1f}/s",
                                refresh=False)  # fmt: skip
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

    def _val_batches(self, batches: list[list[int]]) -> Iterator[dict[str, Any]]:
        """The validation batches behind a progress bar (on a terminal, rank 0 only)."""
        from tqdm import tqdm

        total = sum(len(b) for b in batches) * self.dist.world
        with tqdm(total=total, desc="validation", unit="sample", leave=False,
                  disable=None if self.dist.is_main else True) as bar:  # fmt: skip
            for batch in loader(self.val_set, batches, 0, self.cfg, self.dist):
                interrupt.check()
                yield batch
                bar.update(len(batch["name"]) * self.dist.world)

    def validate_segmentation(self) -> dict[str, float]:
        """Validation cross-entropy, mIoU and pixel accuracy."""
        dist = self.dist
        batches = epoch_batches(len(self.val_set), self.settings.batch_size, 0, 0, dist, False)
        self.model.eval()
        total = torch.zeros(2, dtype=torch.float64, device=dist.device)
        matrix = torch.zeros(NUM_CLASSES, NUM_CLASSES, dtype=torch.int64, device=dist.device)
        with torch.no_grad():
            for batch in self._val_batches(batches):
                x, labels = seg.split_input(tensors(batch, dist.device)[0])
                with autocast(self.precision, dist.device):
                    logits = self.model(x).float()
                total[0] += seg.loss(logits, labels).double() * len(x)
                total[1] += len(x)
                matrix += seg.confusion(logits, labels)
        self.model.train()
        total, matrix = reduce_sum(total, dist), reduce_sum(matrix, dist)
        scores = seg.iou(matrix.cpu())
        return {
            "val_loss": float(total[0] / total[1].clamp(min=1)),
            "val_miou": float(scores["miou"] or 0.0),
            "val_accuracy": float(scores["pixel_accuracy"] or 0.0),
        }

    def validate_depth(self) -> dict[str, float]:
        """Validation loss (the training loss on the target), PSNR and RMSE against the truth."""
        dist = self.dist
        batches = epoch_batches(len(self.val_set), self.settings.batch_size, 0, 0, dist, False)
        self.model.eval()
        sums = torch.zeros(5, dtype=torch.float64, device=dist.device)
        self.examples = None
        with torch.no_grad():
            for batch in self._val_batches(batches):
                x, target, tvalid, truth, valid = tensors(batch, dist.device)
                with autocast(self.precision, dist.device):
                    pred = self.model(x)
                pred = pred.float()
                if self.examples is None:  # the first images: prediction | truth, side by side
                    self.examples = torch.cat([pred[:4], truth[:4]], dim=3).cpu()
                sums[0] += depth_loss(self.settings.loss, pred, target, tvalid).double() * len(x)
                sums[1] += len(x)
                v = valid.to(pred.dtype)
                per_image = ((pred - truth) ** 2 * v).sum((1, 2, 3)) / v.sum((1, 2, 3)).clamp(1)
                per_image = per_image.double().clamp(min=1e-12)  # a perfect image: 120 dB
                sums[2] += (10 * torch.log10(1 / per_image)).sum()
                sums[3] += per_image.sqrt().sum()
                sums[4] += per_image.numel()
        self.model.train()
        total = reduce_sum(sums, dist)
        images = max(float(total[4]), 1.0)
        return {
            "val_loss": float(total[0] / total[1].clamp(min=1)),
            "val_psnr": float(total[2]) / images,
            "val_rmse": float(total[3]) / images,
        }

    def end_epoch(self, train_loss: float, seconds: float) -> dict[str, Any]:
        """Validate, record the epoch's row and the convergence state; returns the row."""
        val = self.validate()
        self.epoch += 1
        improved = val["val_loss"] < self.best
        if improved:
            self.best, self.best_epoch = val["val_loss"], self.epoch
        losses = [float(r["val_loss"]) for r in self.history] + [val["val_loss"]]
        level = self.plateau_level  # the level this epoch trained at
        state = run_convergence(losses, self.settings)
        self.converged = state.converged
        row = {
            "epoch": self.epoch,
            "step": self.step,
            "train_loss": train_loss,
            **val,
            "lr": lr_at(max(self.step - 1, 0), self.total_steps, self.steps_per_epoch,
                        self.settings, level),
            "seconds": seconds,
            "samples_per_s": len(self.train_set) / max(seconds, 1e-9),
            "converged": state.converged,
        }  # fmt: skip
        self.history.append(row)
        return row | {"improved": improved}

    @property
    def plateau_level(self) -> int:
        """The plateau schedule's lr divisions after the epochs in the history (0 otherwise)."""
        return lr_level([float(r["val_loss"]) for r in self.history], self.settings)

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
