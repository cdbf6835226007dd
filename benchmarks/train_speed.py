"""End-to-end training speed: yesterday's path against today's, in one process, same data.

    .venv/bin/python benchmarks/train_speed.py [--data DIR] [--epochs 2] [--batch-size 8]

Paths, each timed over whole epochs after one warm-up epoch (samples/s end to end: data
loading, forward, backward, optimizer step):

- ``before``: per-sample DataLoader over the PNG files (1 worker), NCHW, eager fp32 (the
  trainer before the cache and the fast step);
- ``fp32``: the trainer now (the split's memory-mapped cache, whole batches, channels-last),
  fp32;
- ``bf16``: the same with bf16 autocast (only where the CPU is fast at it);
- ``fp32+compile`` (with ``--compile``): the fp32 path with ``torch.compile``; its warm-up
  epoch, which compiles, is timed apart and printed as the compile cost.

Without ``--data`` it renders the demo's 240 synthetic scenes into build/bench-train/.
Prints one line per path and the speed-ups; the load average before and after says how
quiet the machine was.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import torch
from torch.utils.data import DataLoader

from spdnn_compiler.runtime.data.dataset import DepthDataset
from spdnn_compiler.runtime.train.config import Precision, TrainConfig
from spdnn_compiler.runtime.train.distributed import Dist
from spdnn_compiler.runtime.train.losses import masked_mse
from spdnn_compiler.runtime.train.model import instantiate, plan_from_specs
from spdnn_compiler.runtime.train.recipe import bf16_is_fast
from spdnn_compiler.runtime.train.trainer import Trainer

ROOT = Path(__file__).resolve().parents[1]
SPECS = sorted(str(p) for p in (ROOT / "specs/paper").glob("*.yaml"))


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def set_postfix(self, **values: object) -> None:
        pass


def _data(folder: Path) -> Path:
    if not (folder / "manifest.json").is_file():
        spdnnc = [sys.executable, "-m", "spdnn_compiler", "data"]
        subprocess.run([*spdnnc, "synth", "--out", str(folder), "--count", "240"], check=True)
        subprocess.run([*spdnnc, "targets", str(folder)], check=True)
    return folder


def before(data: Path, epochs: int, batch: int) -> float:
    """The old loop: per-sample loading from PNGs, NCHW, fp32, SGD."""
    plan = plan_from_specs(SPECS)
    torch.manual_seed(0)
    model = instantiate(plan)
    opt = torch.optim.SGD(model.parameters(), lr=0.01, momentum=0.9, nesterov=True)
    dataset = DepthDataset(data, "train", "gray", "post", (80, 264))
    loader = DataLoader(dataset, batch_size=batch, shuffle=True, num_workers=1)
    seen, start = 0, 0.0
    for epoch in range(epochs + 1):
        if epoch == 1:
            seen, start = 0, time.perf_counter()
        for item in loader:
            loss = masked_mse(model(item["input"]), item["target"], item["target_valid"])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            seen += len(item["input"])
    return seen / (time.perf_counter() - start)


def now(data: Path, epochs: int, batch: int, precision: Precision, out: Path,
        compiled: bool = False) -> tuple[float, float]:  # fmt: skip
    """The trainer as it is: cache, whole batches, channels-last, the given precision.

    Returns (samples/s over the timed epochs, seconds of the warm-up epoch)."""
    cfg = TrainConfig(data=str(data), out=str(out), model=SPECS, batch_size=batch,
                      precision=precision, recipe="paper", epochs=epochs + 1,
                      compile=compiled)  # fmt: skip
    trainer = Trainer(cfg, plan_from_specs(SPECS), Dist())
    seen, start = 0, time.perf_counter()
    warmup = 0.0
    for epoch in range(epochs + 1):
        if epoch == 1:
            warmup = time.perf_counter() - start
            seen, start = 0, time.perf_counter()
        trainer.epoch = epoch
        trainer.train_epoch(_NoBar())
        seen += len(trainer.train_set)
    return seen / (time.perf_counter() - start), warmup


def _shown(path: Path) -> str:
    """A path as committed results keep it: relative to the repository when inside it."""
    resolved = path.resolve()
    return str(resolved.relative_to(ROOT)) if resolved.is_relative_to(ROOT) else str(path)


def _cpu() -> str:
    """The CPU's model name and the vector extension torch uses on it."""
    name = "unknown CPU"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            name = next((ln.split(":", 1)[1].strip() for ln in info if ln.startswith("model name")),
                        name)  # fmt: skip
    except OSError:
        pass
    return f"{name}, {torch.backends.cpu.get_cpu_capability()}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path)
    parser.add_argument("--epochs", type=int, default=2, help="timed epochs per path")
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--json", type=Path, help="also write the figures as JSON")
    parser.add_argument("--threads", type=int, help="torch threads (default: torch's choice)")
    parser.add_argument("--compile", action="store_true", help="also time torch.compile (fp32)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    data = args.data or _data(ROOT / "build/bench-train")
    load = os.getloadavg()[0]
    out = ROOT / "build/bench-train-run"
    rates = {"before": before(data, args.epochs, args.batch_size)}
    warmups: dict[str, float] = {}
    rates["fp32"], warmups["fp32"] = now(data, args.epochs, args.batch_size, Precision.FP32, out)
    if bf16_is_fast(torch.device("cpu")):
        rates["bf16"], warmups["bf16"] = now(data, args.epochs, args.batch_size,
                                             Precision.BF16, out)  # fmt: skip
    if args.compile:
        rates["fp32+compile"], warmups["fp32+compile"] = now(
            data, args.epochs, args.batch_size, Precision.FP32, out, compiled=True
        )
    print(f"{torch.get_num_threads()} threads, batch {args.batch_size}, {args.epochs} timed "
          f"epochs; load average {load:.2f} before, {os.getloadavg()[0]:.2f} after")  # fmt: skip
    for name, rate in rates.items():
        ratio = rate / rates["before"]
        warm = f"  (warm-up epoch {warmups[name]:.0f} s)" if name in warmups else ""
        print(f"{name:12s} {rate:7.1f} samples/s  {ratio:4.2f}x{warm}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        record = {
            "rates": rates,
            "warmup_seconds": warmups,
            "threads": torch.get_num_threads(),
            "load_before": load,
            "load_after": os.getloadavg()[0],
            "batch_size": args.batch_size,
            "epochs": args.epochs,
            "data": _shown(data),
            "command": "python benchmarks/train_speed.py " + " ".join(sys.argv[1:]),
            "cpu": _cpu(),
        }
        args.json.write_text(json.dumps(record, indent=1) + "\n")


if __name__ == "__main__":
    main()
