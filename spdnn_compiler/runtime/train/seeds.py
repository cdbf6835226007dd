"""``spdnnc train --seeds 0-9``: one process trains one model per seed, in turn, epoch by epoch.

Each member is the run ``--seed k`` alone would be, in the run folder ``OUT/seed<k>``: the same
initial weights, data order, augmentation draws and dropout masks (each member's Python, NumPy
and torch RNG states are swapped in while it trains, so no member draws from another's stream),
the same checkpoints, logs and ``config.json``. So every other command (eval, predict, export,
``--resume``, inherit) reads a member's folder as any run folder, and a member's first steps
equal a solo run's exactly.

Members share the process (one import, one model plan, one thread pool) and the data: the
split's cache is built once and memory-mapped by every member, so K members cost the page
cache once. Their steps run one after another: on CPUs, K models' convolutions fused into one
grouped convolution or stacked with ``torch.func`` measured slower than K separate ones
(docs/training.md), so the members' compute is not combined.

Resume, Ctrl-C and ``kill -9`` work per member: each member's ``last.pt`` is written at the end
of each of its epochs, and ``--resume`` continues every member from its own (a member that had
not finished its first epoch starts again).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path

from ...errors import Location, ModelError
from ..model import checkpoint
from ..model.config import TrainConfig
from ..model.plan import ModelPlan
from ..model.records import EpochRow
from .distributed import Dist, setup, teardown
from .logs import StepLog
from .run import Echo, done_line, open_run, run_epoch
from .trainer import Trainer


def member_config(cfg: TrainConfig, seed: int) -> TrainConfig:
    """The member's settings: ``cfg`` with ``--seed`` and its folder ``OUT/seed<k>``."""
    body = cfg.model_dump()
    body.update(seed=seed, out=str(Path(cfg.out) / f"seed{seed}"))
    return TrainConfig.model_validate(body)


@dataclass
class Member:
    """One seed's trainer, its step log and its RNG state while the others train."""

    seed: int
    trainer: Trainer
    log: StepLog
    rng: checkpoint.RngState
    started_epoch: int
    echo: Echo
    held: ExitStack  # its run folder's lock

    @contextmanager
    def active(self) -> Iterator[None]:
        """Its RNG streams swapped in while it trains (and saved back after)."""
        checkpoint.set_rng_state(self.rng)
        try:
            yield
        finally:
            self.rng = checkpoint.rng_state()


def train_seeds(
    cfg: TrainConfig,
    seeds: list[int],
    input_channels: int | None,
    resume: bool,
    echo: Echo,
    plan: ModelPlan | None = None,
) -> dict[int, EpochRow | None]:
    """The whole ``spdnnc train --seeds``: one run per seed in ``OUT/seed<k>``; returns each
    member's last history row. ``resume``: members with a ``last.pt`` continue from it (the
    others start); ``plan``: the model, when the caller has planned it already."""
    dist = setup(cfg.device.value)
    members: list[Member] = []
    held = ExitStack()  # each member's folder lock
    try:
        if dist.active:
            raise ModelError(
                "--seeds trains its models in one process; it does not run under torchrun",
                hint="drop --seeds under torchrun, or run --seeds without torchrun",
            )
        for seed in seeds:
            member = _open(member_config(cfg, seed), input_channels, plan, dist, resume, echo)
            held.enter_context(member.held)
            plan = member.trainer.plan  # planned once, for every member
            members.append(member)
        _train(members, echo)
        return {m.seed: (m.trainer.history[-1] if m.trainer.history else None) for m in members}
    finally:
        for member in members:
            member.log.close()
        held.close()
        teardown(dist)


def _open(
    cfg: TrainConfig,
    input_channels: int | None,
    plan: ModelPlan | None,
    dist: Dist,
    resume: bool,
    echo: Echo,
) -> Member:
    """One member, started or resumed (a member without ``last.pt`` starts from scratch)."""
    named: Echo = lambda text: echo(f"seed {cfg.seed}: {text}")  # noqa: E731
    resume = resume and (Path(cfg.out) / "last.pt").is_file()
    held = ExitStack()
    trainer = open_run(cfg, input_channels, plan, dist, resume, named, held)
    log = StepLog(trainer.run, trainer.step, trainer.settings.tensorboard, dist.is_main)
    return Member(cfg.seed, trainer, log, checkpoint.rng_state(), trainer.epoch, named, held)


def _train(members: list[Member], echo: Echo) -> None:
    """Epoch by epoch, each unfinished member in turn, until all have finished."""
    start = time.perf_counter()

    def eta() -> float:  # the seconds left for all members, at the rate so far
        done = sum(m.trainer.epoch - m.started_epoch for m in members)
        left = sum(
            m.trainer.settings.epochs - m.trainer.epoch for m in members if not m.trainer.finished
        )
        return (time.perf_counter() - start) / max(done, 1) * left

    while pending := [m for m in members if not m.trainer.finished]:
        for member in pending:
            with member.active():
                run_epoch(member.trainer, member.log, member.echo, eta)
    for member in members:
        echo(f"seed {member.seed}: {done_line(member.trainer)}")


def check_out(out: str) -> None:
    """``--out`` of a multi-seed run must not itself be a run folder."""
    if (Path(out) / "last.pt").is_file():
        raise ModelError(
            "this folder holds a single-seed run; --seeds writes one folder per seed inside --out",
            Location(out),
            hint="choose another --out for the multi-seed run",
        )
