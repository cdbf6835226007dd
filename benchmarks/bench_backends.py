"""Speed of the emitted paper model per backend, against the machine's float32 matmul rate.

Usage: python benchmarks/bench_backends.py [MODEL...] [--threads 2] [--batch 1,8] [--runs 3]
                                           [--repeats 20] [--compile] [--train] [--cpu-time]

MODEL defaults to generated/model.py (spec files or a checkpoint work too). Each run is a full
``runtime.infer.bench.bench`` (matmul rate measured in it, same threads); with several
runs the table of the last run is printed, then the range of ``fraction_of_matmul`` over runs,
since other processes on a shared machine move every figure. ``--cpu-time`` times one thread by
its CPU time (``time.thread_time``), which such neighbours disturb much less.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from spdnn_compiler.runtime.infer.bench import bench, format_table, model_flops
from spdnn_compiler.runtime.train.model import load_for_inference

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    """Print the bench table (and the spread over runs) for a model."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("model", nargs="*", default=[str(ROOT / "generated" / "model.py")])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--batch", default="1,8")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--backends", default="eager,folded,onnx")
    parser.add_argument("--compile", action="store_true")
    parser.add_argument("--train", action="store_true")
    parser.add_argument("--cpu-time", action="store_true", help="thread CPU time, 1 thread")
    args = parser.parse_args()
    loaded = load_for_inference(args.model)
    spec_size = loaded.size
    flops = model_flops(
        loaded.model, loaded.channels, loaded.size, loaded.plan.spec_yaml, spec_size
    )
    threads = 1 if args.cpu_time else args.threads
    clock = time.thread_time if args.cpu_time else time.perf_counter
    batches = tuple(int(b) for b in args.batch.split(","))
    print(
        f"{' '.join(args.model)}: {flops:,} FLOPs per sample at {loaded.size[0]}x{loaded.size[1]}, "
        f"{threads} threads, {'thread CPU time' if args.cpu_time else 'wall clock'}"
    )
    spread: dict[tuple[str, int], list[float]] = defaultdict(list)
    records: list[dict[str, Any]] = []
    for _ in range(args.runs):
        records = bench(
            loaded.model,
            loaded.channels,
            loaded.size,
            batches=batches,
            threads=threads,
            backends=tuple(args.backends.split(",")),
            compile=args.compile,
            train=args.train,
            repeats=args.repeats,
            flops=flops,
            clock=clock,
            log=None,
        )
        for rec in records:
            spread[(rec["backend"], rec["batch"])].append(rec["fraction_of_matmul"])
    print(format_table(records), end="")
    if args.runs > 1:
        print(f"fraction of matmul over {args.runs} runs (min-max):")
        for (backend, batch), values in spread.items():
            print(f"  {backend:8s} batch {batch}: {min(values):.2f}-{max(values):.2f}")


if __name__ == "__main__":
    main()
