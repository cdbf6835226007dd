"""Speed of the emitted paper model per backend, against the machine's float32 matmul rate.

Usage: python benchmarks/bench_backends.py [MODEL...] [--threads 2] [--batch 1,8] [--runs 3]
                                           [--repeats 20] [--precision fp32,bf16]
                                           [--compile] [--train] [--cpu-time]

MODEL defaults to generated/model.py (spec files or a checkpoint work too). Each run is a full
``runtime.infer.bench.bench`` (backends and matmul interleaved in rounds, the best-of matmul rate
as the denominator); with several runs the table of the last run is printed, then the range of
the best ``fraction_of_matmul`` over runs and the load average each run saw. ``--cpu-time``
times one thread by the process's CPU time, which neighbours on a shared machine disturb much
less than the wall clock.
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

from spdnn_compiler.runtime.train.model import load_for_inference

from spdnn_compiler.runtime.infer.bench import BenchRun, bench, format_table

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    """Print the bench table (and the spread over runs) for a model."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("model", nargs="*", default=[str(ROOT / "generated" / "model.py")])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--batch", default="1,8")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--backends", default="eager,folded,onnxruntime,openvino")
    parser.add_argument("--precision", default="fp32")
    parser.add_argument("--compile", action="store_true")
    parser.add_argument("--train", action="store_true")
    parser.add_argument("--cpu-time", action="store_true", help="process CPU time, 1 thread")
    args = parser.parse_args()
    loaded = load_for_inference(args.model)
    threads = None if args.cpu_time else args.threads
    batches = tuple(int(b) for b in args.batch.split(","))
    how = "1 thread, process CPU time" if args.cpu_time else f"{threads} threads, wall clock"
    print(
        f"{' '.join(args.model)}: {loaded.plan.flops or 0:,} FLOPs per sample at "
        f"{loaded.size[0]}x{loaded.size[1]}, {how}"
    )
    spread: dict[tuple[str, str, int], list[float]] = defaultdict(list)
    run: BenchRun | None = None
    for _ in range(args.runs):
        run = bench(
            loaded.model,
            loaded.channels,
            loaded.size,
            batches=batches,
            threads=threads,
            backends=tuple(args.backends.split(",")),
            precisions=tuple(args.precision.split(",")),
            compile=args.compile,
            train=args.train,
            repeats=args.repeats,
            flops=loaded.plan.flops,
            clock="cpu" if args.cpu_time else "wall",
        )
        for rec in run.records:
            spread[(rec.backend, rec.precision, rec.batch)].append(rec.fraction_of_matmul)
        print(f"run: load average {run.meta.load_before:.2f} -> {run.meta.load_after:.2f}")
    if run is None:
        return
    print(format_table(run.records, run.meta), end="")
    for line in run.warnings:
        print(f"warning: {line}")
    if args.runs > 1:
        print(f"best fraction of matmul over {args.runs} runs (min-max):")
        for (backend, precision, batch), values in spread.items():
            print(f"  {backend:11s} {precision} batch {batch}: {min(values):.2f}-{max(values):.2f}")


if __name__ == "__main__":
    main()
