"""Training throughput ledger: samples/s per model, model-samples/s, GFLOP/s, fraction of matmul.

    .venv/bin/python benchmarks/train_speed.py [--data DIR] [--limit 64] [--rounds 3]
        [--seeds 1,4,10] [--threads 2] [--batch-size 8] [--json FILE]

Paths, on the paper's merged model, timed as whole epochs (training and validation) in rounds
that interleave every path with a 2048² fp32 matmul, so load that comes and goes hits them
alike; each figure is the best and the median over the rounds (a first, untimed round warms up):

- ``before``: a plain eager fp32 loop (per-sample DataLoader decoding the PNGs, 1 worker,
  NCHW, SGD, MSE), no validation;
- ``fp32`` (``bf16``): the trainer, one model: the split's memory-mapped cache, whole batches,
  channels-last, the default recipe (AdamW, mse+rel+ssim), validation included;
- ``fp32 seeds K``: ``spdnnc train --seeds`` with K members in one process, each an epoch in
  turn with its own RNG streams (the per-model rate is model-samples/s / K);
- ``step fp32``: the training step alone on one fixed batch (no data, no validation): the
  step's own rate; ``1 - fp32 / step fp32`` is the epoch's share of non-step work.

GFLOP/s counts a training step as 3× the forward FLOPs (forward, both backward convolutions),
the rule ``spdnnc bench --train`` uses; ``fraction_of_matmul`` divides it by the round's
best-of matmul rate. bf16 paths run only where the CPU is fast at bf16 (AMX, AVX-512 BF16).
Without ``--data`` it renders the demo's 240 synthetic scenes into build/bench-train/. The load
average before and after says how quiet the machine was; the CPU's name is recorded.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch.utils.data import DataLoader, Subset

from spdnn_compiler.runtime.data.dataset import DepthDataset
from spdnn_compiler.runtime.infer.bench_runners import matmul_runner, timed
from spdnn_compiler.runtime.model import checkpoint
from spdnn_compiler.runtime.model.build import instantiate
from spdnn_compiler.runtime.model.config import Precision, TrainConfig
from spdnn_compiler.runtime.model.device import bf16_is_fast
from spdnn_compiler.runtime.model.plan import plan_from_specs
from spdnn_compiler.runtime.model.toolrecords import LedgerRow, TrainLedger
from spdnn_compiler.runtime.train.batches import tensors
from spdnn_compiler.runtime.train.distributed import Dist
from spdnn_compiler.runtime.train.losses import depth_loss, masked_mse
from spdnn_compiler.runtime.train.recipe import autocast
from spdnn_compiler.runtime.train.seeds import member_config
from spdnn_compiler.runtime.train.trainer import Trainer

ROOT = Path(__file__).resolve().parents[1]
SPECS = sorted(str(p) for p in (ROOT / "specs/paper").glob("*.yaml"))
MATMUL = 2048


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def set_postfix(self, **values: object) -> None:
        pass


@dataclass
class Path_:
    """One timed path: ``run()`` does one unit of work and returns the model-samples it did."""

    name: str
    models: int
    run: Callable[[], int]
    rates: list[float] = field(default_factory=list)  # model-samples/s, one per round


def _data(folder: Path) -> Path:
    if not (folder / "manifest.json").is_file():
        spdnnc = [sys.executable, "-m", "spdnn_compiler", "data"]
        subprocess.run([*spdnnc, "synth", "--out", str(folder), "--count", "240"], check=True)
        subprocess.run([*spdnnc, "targets", str(folder)], check=True)
    return folder


def before(data: Path, limit: int, batch: int) -> Path_:
    """The plain loop: per-sample loading from PNGs, NCHW, fp32, SGD, MSE."""
    torch.manual_seed(0)
    model = instantiate(plan_from_specs(SPECS))
    opt = torch.optim.SGD(model.parameters(), lr=0.01, momentum=0.9, nesterov=True)
    dataset = DepthDataset(data, "train", "gray", "post", (80, 264), cache=False)
    subset = Subset(dataset, range(min(limit, len(dataset))))
    loader = DataLoader(subset, batch_size=batch, shuffle=True, num_workers=1)

    def epoch() -> int:
        seen = 0
        for item in loader:
            loss = masked_mse(model(item["input"]), item["target"], item["target_valid"])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            seen += len(item["input"])
        return seen

    return Path_("before", 1, epoch)


def _config(data: Path, limit: int, batch: int, precision: Precision) -> TrainConfig:
    out = str(ROOT / "build/bench-train-run")
    return TrainConfig(
        data=str(data), out=out, model=SPECS, batch_size=batch, limit=limit, precision=precision
    )


def members(cfg: TrainConfig, seeds: int, name: str) -> Path_:
    """``--seeds 0..K-1``: K trainers in one process, an epoch each in turn, RNGs swapped."""
    plan = plan_from_specs(SPECS)
    trainers = [Trainer(member_config(cfg, k), plan, Dist()) for k in range(seeds)]
    states = [checkpoint.rng_state() for _ in trainers]

    def epoch() -> int:
        seen = 0
        for k, trainer in enumerate(trainers):
            checkpoint.set_rng_state(states[k])
            trainer.train_epoch(_NoBar())
            trainer.validate()
            states[k] = checkpoint.rng_state()
            seen += len(trainer.train_set)
        return seen

    return Path_(name, seeds, epoch)


def step_only(cfg: TrainConfig, name: str) -> Path_:
    """The trainer's step on one fixed batch, repeated for one epoch's steps: no data work."""
    trainer = Trainer(cfg, plan_from_specs(SPECS), Dist())
    batch = trainer.train_set.batch(list(range(cfg.batch_size)), 0)
    x, target, valid, _, _ = tensors(batch, trainer.dist.device)
    settings, model, opt = trainer.settings, trainer.model, trainer.optimizer

    def epoch() -> int:
        for _ in range(trainer.steps_per_epoch):
            with autocast(trainer.precision, trainer.dist.device):
                pred = model(x)
            loss = depth_loss(settings.loss, pred.float(), target, valid)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        return trainer.steps_per_epoch * len(x)

    return Path_(name, 1, epoch)


def paths(args: argparse.Namespace, data: Path) -> list[Path_]:
    """Every path this CPU runs: fp32 always, bf16 where the CPU is fast at it."""
    found = [before(data, args.limit, args.batch_size)]
    precisions = [Precision.FP32]
    if bf16_is_fast(torch.device("cpu")):
        precisions.append(Precision.BF16)
    for precision in precisions:
        cfg = _config(data, args.limit, args.batch_size, precision)
        tag = precision.value
        for k in args.seeds:
            found.append(members(cfg, k, tag if k == 1 else f"{tag} seeds {k}"))
        found.append(step_only(cfg, f"step {tag}"))
    return found


def measure(found: list[Path_], rounds: int) -> list[float]:
    """Interleaved rounds (the first untimed); returns the matmul's GFLOP/s of each round."""
    mm, matmul = matmul_runner(MATMUL), []
    for index in range(rounds + 1):
        best = min(timed(mm, time.perf_counter) for _ in range(3))
        if index:
            matmul.append(2 * MATMUL**3 / best / 1e9)
        for path in found:
            start = time.perf_counter()
            done = path.run()
            if index:
                path.rates.append(done / (time.perf_counter() - start))
        print(f"round {index}/{rounds} done", file=sys.stderr)
    return matmul


def ledger(found: list[Path_], matmul: list[float], flops: int) -> dict[str, LedgerRow]:
    """Per path: rates per model and in all (best, median), GFLOP/s, fraction of matmul."""
    peak = max(matmul)
    rows: dict[str, LedgerRow] = {}
    for path in found:
        best, median = max(path.rates), statistics.median(path.rates)
        gflops = best * 3 * flops / 1e9
        rows[path.name] = LedgerRow(
            models=path.models,
            samples_per_s_per_model=best / path.models,
            samples_per_s_per_model_median=median / path.models,
            model_samples_per_s=best,
            model_samples_per_s_median=median,
            gflops=gflops,
            fraction_of_matmul=gflops / peak,
            fraction_of_matmul_median=median * 3 * flops / 1e9 / statistics.median(matmul),
        )
    return rows


def _cpu() -> str:
    """The CPU's model name and the vector extension torch uses on it."""
    name = "unknown CPU"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            lines = [ln for ln in info if ln.startswith("model name")]
        name = lines[0].split(":", 1)[1].strip() if lines else name
    except OSError:
        pass
    return f"{name}, {torch.backends.cpu.get_cpu_capability()}"


def _print(rows: dict[str, LedgerRow], header: str) -> None:
    print(header)
    print(
        f"{'path':16s} {'models':>6s} {'per model':>10s} {'in all':>9s} {'GFLOP/s':>8s} "
        f"{'of matmul':>9s} {'vs before':>9s}"
    )
    base = rows["before"].model_samples_per_s
    for name, r in rows.items():
        print(
            f"{name:16s} {r.models:6.0f} {r.samples_per_s_per_model:10.1f} "
            f"{r.model_samples_per_s:9.1f} {r.gflops:8.1f} "
            f"{r.fraction_of_matmul:9.2f} {r.model_samples_per_s / base:8.2f}x"
        )


def _seeds(text: str) -> list[int]:
    return [int(k) for k in text.split(",")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path)
    parser.add_argument("--limit", type=int, default=64, help="training samples per epoch")
    parser.add_argument("--rounds", type=int, default=3, help="timed rounds")
    parser.add_argument("--seeds", type=_seeds, default=[1, 4, 10], help="K values, e.g. 1,4")
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--json", type=Path, help="also write the ledger as JSON")
    parser.add_argument("--threads", type=int, help="torch threads (default: torch's choice)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    data = args.data or _data(ROOT / "build/bench-train")
    load = os.getloadavg()[0]
    found = paths(args, data)
    matmul = measure(found, args.rounds)
    flops = plan_from_specs(SPECS).flops or 0
    rows = ledger(found, matmul, flops)
    after = os.getloadavg()[0]
    header = (
        f"{_cpu()}; {torch.get_num_threads()} threads, batch {args.batch_size}, "
        f"{args.limit} training samples, {args.rounds} rounds; matmul best "
        f"{max(matmul):.0f} GFLOP/s; load average {load:.2f} before, {after:.2f} after"
    )
    _print(rows, header)
    if args.json:
        record = TrainLedger(
            paths=rows,
            matmul_gflops=matmul,
            forward_flops_per_sample=flops,
            threads=torch.get_num_threads(),
            load_before=load,
            load_after=after,
            batch_size=args.batch_size,
            limit=args.limit,
            rounds=args.rounds,
            command="python benchmarks/train_speed.py " + " ".join(sys.argv[1:]),
            cpu=_cpu(),
        )
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(record.text())


if __name__ == "__main__":
    main()
