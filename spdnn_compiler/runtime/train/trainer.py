"""Training as in the paper: masked MSE, SGD with Nesterov momentum, validation every epoch.

One process, or several under ``torchrun`` (DistributedDataParallel: gloo on CPU, NCCL on GPUs;
rank 0 logs and writes checkpoints). Every epoch ends with ``RUN/last.pt`` (and ``RUN/best.pt``
when validation improved), ``RUN/log.csv`` and ``RUN/loss.png``, all written atomically; the
checkpoint holds every RNG state, so a killed run resumed with ``--resume`` ends with the same
weights, bit for bit, as one that was never interrupted (on CPU).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn
from torch.utils.data import DataLoader, Subset

from ...errors import Location, ModelError
from ...fileio import write_atomic
from . import checkpoint
from .distributed import Dist, reduce_sum
from .model import ModelPlan, check_io, input_shape, instantiate, parameter_count

# Settings that must not change when a run is resumed (the weights would not mean the same).
FIXED_ON_RESUME = (
    "input", "target", "batch_size", "lr", "momentum", "seed", "augment", "limit", "init"
)  # fmt: skip
LOG_COLUMNS = ("epoch", "step", "train_loss", "val_loss", "val_psnr", "val_rmse", "lr", "seconds")


@dataclass
class TrainConfig:
    """Everything that defines a run; stored in ``config.json`` and in every checkpoint."""

    data: str
    out: str
    model: str = ""
    input: str = "gray"
    target: str = "post"
    epochs: int = 10
    batch_size: int = 8
    lr: float = 0.01
    momentum: float = 0.9
    seed: int = 0
    workers: int = 1
    device: str = "auto"
    augment: str = "none"
    limit: int | None = None
    threads: int | None = None
    init: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for JSON and checkpoints."""
        return dataclasses.asdict(self)


def masked_mse(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Mean squared error over the target's valid pixels. (B,1,H,W) each."""
    weight = valid.to(pred.dtype)
    return ((pred - target) ** 2 * weight).sum() / weight.sum().clamp(min=1.0)


def _datasets(cfg: TrainConfig, size: tuple[int, int]) -> tuple[Any, Any]:
    """Training and validation sets at the model's input size."""
    from ..data.dataset import DepthDataset

    common: dict[str, Any] = {"inputs": cfg.input, "target": cfg.target, "size": size}
    train = DepthDataset(cfg.data, "train", seed=cfg.seed, **{**common, "augment": cfg.augment})
    if cfg.limit is not None:
        train.names = train.names[: cfg.limit]
    if not train.names:
        raise ModelError(
            "the training split is empty",
            Location(cfg.data),
            hint="make more samples: spdnnc data synth --count N",
        )
    val = DepthDataset(cfg.data, "val", seed=cfg.seed, **common)
    return train, val


def _loader(dataset: Any, cfg: TrainConfig, dist: Dist, epoch: int, train: bool) -> DataLoader:
    """Batches of one epoch; the order depends only on (seed, epoch), never on global RNG."""
    if train:
        from torch.utils.data.distributed import DistributedSampler

        sampler: Any = DistributedSampler(
            dataset, dist.world, dist.rank, shuffle=True, seed=cfg.seed
        )
        sampler.set_epoch(epoch)
        dataset.set_epoch(epoch)
    else:  # each rank validates its own share, then the sums are reduced
        dataset = Subset(dataset, range(dist.rank, len(dataset), dist.world))
        sampler = None
    return DataLoader(
        dataset,
        batch_size=cfg.batch_size,
        sampler=sampler,
        num_workers=cfg.workers,
        generator=torch.Generator().manual_seed(cfg.seed * 100_003 + epoch),
        persistent_workers=False,
        pin_memory=dist.device.type == "cuda",
    )


def _tensors(batch: dict[str, Any], device: torch.device) -> Iterator[torch.Tensor]:
    """input, target, target_valid, normalised truth, truth_valid on the device."""
    from ..data.camera import MAX_DEPTH

    yield batch["input"].to(device, non_blocking=True)
    yield batch["target"].to(device, non_blocking=True)
    yield batch["target_valid"].to(device, non_blocking=True)
    yield (batch["depth"] / MAX_DEPTH).clamp(0, 1).to(device, non_blocking=True)
    yield batch["valid"].to(device, non_blocking=True)


def validate(model: nn.Module, loader: DataLoader, dist: Dist) -> dict[str, float]:
    """Validation loss (masked MSE against the target) and PSNR/RMSE against the ground truth."""
    model.eval()
    sums = torch.zeros(5, dtype=torch.float64, device=dist.device)
    with torch.no_grad():
        for batch in loader:
            x, target, tvalid, truth, valid = _tensors(batch, dist.device)
            pred = model(x)
            w = tvalid.to(pred.dtype)
            sums[0] += ((pred - target) ** 2 * w).sum().double()
            sums[1] += w.sum().double()
            v = valid.to(pred.dtype)
            per_image = ((pred - truth) ** 2 * v).sum((1, 2, 3)) / v.sum((1, 2, 3)).clamp(min=1)
            per_image = per_image.double().clamp(min=1e-12)  # a perfect image: PSNR 120 dB
            sums[2] += (10 * torch.log10(1 / per_image)).sum()
            sums[3] += per_image.sqrt().sum()
            sums[4] += per_image.numel()
    model.train()
    total = reduce_sum(sums, dist)
    images = max(float(total[4]), 1.0)
    return {
        "val_loss": float(total[0] / total[1].clamp(min=1)),
        "val_psnr": float(total[2]) / images,
        "val_rmse": float(total[3]) / images,
    }


def _write_log(run: Path, history: list[dict[str, Any]]) -> None:
    """log.csv and loss.png from the whole history (rewritten, so a resume never duplicates)."""
    lines = [",".join(LOG_COLUMNS)]
    for row in history:
        lines.append(",".join(_cell(row[c]) for c in LOG_COLUMNS))
    write_atomic(run / "log.csv", "\n".join(lines) + "\n")
    from ..plots import loss_curves

    write_atomic(run / "loss.png", loss_curves({"train": history}))


def _cell(value: object) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)


class Trainer:
    """One run: model, optimizer, data and the state that a checkpoint restores."""

    def __init__(self, cfg: TrainConfig, plan: ModelPlan, dist: Dist) -> None:
        self.cfg, self.plan, self.dist = cfg, plan, dist
        self.run = Path(cfg.out)
        torch.manual_seed(cfg.seed)  # the same initial weights on every rank
        self.model = instantiate(plan)
        shape = input_shape(self.model) or (1, 80, 264)
        self.size = (shape[1], shape[2])
        channels = 2 if cfg.input == "gray+seg" else 1
        if shape[0] != channels:
            raise ModelError(
                f"the model takes {shape[0]} input channel(s) but --input {cfg.input} gives "
                f"{channels}",
                Location(plan.origin),
                hint="merge with --input-channels 2 for gray+seg, or pass --input "
                + ("gray+seg" if shape[0] == 2 else "gray"),
            )
        if cfg.init:  # warm start (spdnnc inherit); a resume overwrites it with the checkpoint
            from .inherit import load_init

            self.model.load_state_dict(load_init(cfg.init, plan.source_sha256))
        check_io(self.model, channels, self.size, plan.origin)
        self.model.to(dist.device)
        self.optimizer = torch.optim.SGD(
            self.model.parameters(), lr=cfg.lr, momentum=cfg.momentum, nesterov=cfg.momentum > 0
        )
        self.train_set, self.val_set = _datasets(cfg, self.size)
        self.epoch, self.step = 0, 0
        self.best = math.inf
        self.history: list[dict[str, Any]] = []
        self.net: nn.Module = dist.wrap(self.model)

    def payload(self) -> dict[str, Any]:
        """The checkpoint's content."""
        return {
            "model": self.model.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "epoch": self.epoch,
            "step": self.step,
            "best_val_loss": self.best,
            "history": self.history,
            "rng": checkpoint.rng_state(),
            "config": self.cfg.to_dict(),
            "spec_yaml": self.plan.spec_yaml,
            "source_sha256": self.plan.source_sha256,
            "model_file": self.plan.module_file,
            "parameters": parameter_count(self.model),
            "input_shape": [self.train_set.channels, *self.size],
        }

    def restore(self, ckpt: dict[str, Any], where: str) -> None:
        """Continue from a checkpoint of the same run."""
        old = ckpt["config"]
        if ckpt["source_sha256"] != self.plan.source_sha256:
            raise ModelError(
                "the checkpoint is of another model than the one given",
                Location(where),
                hint="resume with the MODEL the run started with",
            )
        if Path(old["data"]).resolve() != Path(self.cfg.data).resolve():
            raise ModelError(
                f"the run was trained on {old['data']}, not {self.cfg.data}",
                Location(where),
                hint="resume with the same --data folder",
            )
        changed = [k for k in FIXED_ON_RESUME if old.get(k) != getattr(self.cfg, k)]
        if changed:
            was = ", ".join(f"--{k.replace('_', '-')} {old.get(k)}" for k in changed)
            raise ModelError(
                f"the run was started with {was}",
                Location(where),
                hint="resume with the same settings (only --epochs, --workers, "
                "--threads and --device may change)",
            )
        self.model.load_state_dict(ckpt["model"])
        self.optimizer.load_state_dict(ckpt["optimizer"])
        self.epoch, self.step = int(ckpt["epoch"]), int(ckpt["step"])
        self.best = float(ckpt["best_val_loss"])
        self.history = list(ckpt["history"])
        checkpoint.set_rng_state(ckpt["rng"])

    def train_epoch(self, bar: Any) -> float:
        """One pass over the training set; returns the mean training loss."""
        self.net.train()
        loader = _loader(self.train_set, self.cfg, self.dist, self.epoch, train=True)
        total, count, seen, start = 0.0, 0, 0, time.perf_counter()
        for batch in loader:
            x, target, tvalid, _, _ = _tensors(batch, self.dist.device)
            loss = masked_mse(self.net(x), target, tvalid)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            self.step += 1
            value = float(reduce_sum(loss.detach().double(), self.dist)) / self.dist.world
            if not math.isfinite(value):
                raise ModelError(
                    f"the training loss became {value} at step {self.step} (epoch "
                    f"{self.epoch + 1}); stopped, the last good checkpoint is kept",
                    Location(str(self.run / "last.pt")),
                    hint="lower --lr, or check the data with spdnnc data stats",
                )
            total, count = total + value * len(x), count + len(x)
            seen += len(x) * self.dist.world
            rate = seen / max(time.perf_counter() - start, 1e-9)
            bar.update(len(x) * self.dist.world)
            bar.set_postfix(loss=f"{total / count:.4f}", rate=f"{rate:.1f}/s", refresh=False)
        return total / max(count, 1)

    def save(self, improved: bool) -> None:
        """last.pt always, best.pt when validation improved (rank 0 only)."""
        if not self.dist.is_main:
            return
        payload = self.payload()
        checkpoint.save(self.run / "last.pt", payload)
        if improved:
            checkpoint.save(self.run / "best.pt", payload)
        _write_log(self.run, self.history)


def epoch_line(row: dict[str, Any], epochs: int) -> str:
    """The one summary line printed per epoch."""
    return (
        f"epoch {row['epoch']}/{epochs}  train {row['train_loss']:.5f}  val {row['val_loss']:.5f}"
        f"  PSNR {row['val_psnr']:.2f} dB  RMSE {row['val_rmse']:.4f}  {row['samples_per_s']:.1f}"
        f" samples/s  {row['seconds']:.0f} s"
    )


def fit(trainer: Trainer, echo: Any) -> dict[str, Any]:
    """Train until ``cfg.epochs``; returns the last history row."""
    from tqdm import tqdm

    cfg, dist = trainer.cfg, trainer.dist
    val_loader_epoch = 0  # validation order never changes
    while trainer.epoch < cfg.epochs:
        start = time.perf_counter()
        with tqdm(
            total=len(trainer.train_set),
            desc=f"epoch {trainer.epoch + 1}/{cfg.epochs}",
            unit="sample",
            disable=None if dist.is_main else True,
            leave=False,
        ) as bar:
            train_loss = trainer.train_epoch(bar)
        seconds = time.perf_counter() - start
        val = validate(
            trainer.model, _loader(trainer.val_set, cfg, dist, val_loader_epoch, False), dist
        )
        trainer.epoch += 1
        row = {
            "epoch": trainer.epoch,
            "step": trainer.step,
            "train_loss": train_loss,
            **val,
            "lr": cfg.lr,
            "seconds": seconds,
            "samples_per_s": len(trainer.train_set) / max(seconds, 1e-9),
        }
        trainer.history.append(row)
        improved = row["val_loss"] < trainer.best
        trainer.best = min(trainer.best, row["val_loss"])
        trainer.save(improved)
        if dist.is_main:
            echo(epoch_line(row, cfg.epochs))
        dist.barrier()
    return trainer.history[-1] if trainer.history else {}


def write_config(cfg: TrainConfig, plan: ModelPlan) -> None:
    """config.json of the run (settings, the model's origin and source hash)."""
    body = {
        **cfg.to_dict(),
        "model_origin": plan.origin,
        "source_sha256": plan.source_sha256,
        "spec_yaml": plan.spec_yaml,
        "torch": torch.__version__,
    }
    write_atomic(Path(cfg.out) / "config.json", json.dumps(body, indent=2, sort_keys=True) + "\n")


def _short(origin: str) -> str:
    """Spec paths as the networks they name: ``8 specs (net1 ... net8)``."""
    paths = origin.split(" ")
    if len(paths) < 3:
        return origin
    return f"{len(paths)} specs ({Path(paths[0]).stem} ... {Path(paths[-1]).stem})"


def _prepare_folder(run: Path, resume: bool) -> None:
    """Refuse to overwrite a run, or to resume one that is not there."""
    last = run / "last.pt"
    if resume and not last.is_file():
        raise ModelError(
            "there is no run to resume here (no last.pt)",
            Location(str(run)),
            hint="start it without --resume",
        )
    if not resume and (last.is_file() or (run / "config.json").is_file()):
        raise ModelError(
            "this folder already holds a training run",
            Location(str(run)),
            hint="continue it with --resume, or choose another --out",
        )
    try:
        run.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        message = f"cannot create the run folder: {exc.strerror}"
        raise ModelError(message, Location(str(run))) from None


def train_run(
    model: list[str], cfg: TrainConfig, input_channels: int | None, resume: bool, echo: Any
) -> dict[str, Any]:
    """The whole ``spdnnc train``: plan the model, prepare the run, train, checkpoint."""
    from .distributed import setup, teardown
    from .model import resolve

    dist = setup(cfg.device)
    try:
        run = Path(cfg.out)
        if dist.is_main:
            _prepare_folder(run, resume)
        dist.barrier()
        plan = resolve(model, input_channels)
        trainer = Trainer(cfg, plan, dist)
        if resume:
            trainer.restore(checkpoint.load(run / "last.pt"), str(run / "last.pt"))
            if trainer.epoch >= cfg.epochs:
                echo(
                    f"{run} has trained {trainer.epoch} epochs already; pass a larger --epochs "
                    "to extend it"
                )
                return trainer.history[-1] if trainer.history else {}
        elif dist.is_main:
            write_config(cfg, plan)
        if dist.is_main:
            where = f"{dist.world} processes" if dist.active else str(dist.device)
            echo(
                f"model {_short(plan.origin)}: {parameter_count(trainer.model):,} parameters, "
                "input "
                f"{trainer.train_set.channels}x{trainer.size[0]}x{trainer.size[1]}; "
                f"{len(trainer.train_set)} training / {len(trainer.val_set)} validation samples"
                f"; {where}" + (f"; resuming after epoch {trainer.epoch}" if resume else "")
            )
        last = fit(trainer, echo)
        if dist.is_main:
            echo(
                f"done: {run / 'last.pt'}, best validation loss {trainer.best:.5f} in "
                f"{run / 'best.pt'}"
            )
        return last
    finally:
        teardown(dist)
