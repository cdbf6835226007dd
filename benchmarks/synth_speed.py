"""Synth throughput: samples/s of ``spdnnc data synth`` at 160x528 (goal: >= 20 on 2 cores).

Usage: python benchmarks/synth_speed.py [--count 120] [--jobs N] [--size 160x528]
Renders into a temporary folder (deleted afterwards) and prints one line per setting, then the
CPU time of one ``render_sample`` (rendering only, no files): on a shared machine that figure
moves far less than samples/s when other jobs compete for the cores.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from spdnn_compiler.runtime.data.camera import Rig
from spdnn_compiler.runtime.data.synth import generate, render_sample
from spdnn_compiler.runtime.workers import default_jobs


def measure(count: int, jobs: int, size: tuple[int, int]) -> float:
    """Samples per second for one fresh synth run (all files written, PNGs encoded)."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        written = generate(Path(tmp) / "ds", count, seed=0, size=size, jobs=jobs)
        elapsed = time.perf_counter() - start
    assert written == count
    return count / elapsed


def render_cpu_ms(count: int, size: tuple[int, int]) -> float:
    """Best-of-3 mean CPU milliseconds of ``render_sample`` over ``count`` indices."""
    rig = Rig.kitti(*size)
    render_sample(0, 0, rig)  # textures and noise bank built outside the timing
    best = float("inf")
    for _ in range(3):
        start = time.process_time()
        for index in range(count):
            render_sample(index, 0, rig)
        best = min(best, (time.process_time() - start) / count)
    return 1000.0 * best


def main() -> None:
    """Print samples/s for 1 worker and for all CPUs."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--count", type=int, default=120)
    parser.add_argument("--jobs", type=int, default=None)
    parser.add_argument("--size", default="160x528")
    args = parser.parse_args()
    h, w = (int(v) for v in args.size.split("x"))
    cpus = default_jobs()
    settings = [args.jobs] if args.jobs else sorted({1, cpus})
    print(f"synth {h}x{w}, {args.count} samples, {cpus} CPUs ({os.cpu_count()} on the machine)")
    for jobs in settings:
        rate = measure(args.count, jobs, (h, w))
        print(f"jobs={jobs}: {rate:.1f} samples/s")
    print(f"render_sample: {render_cpu_ms(min(args.count, 20), (h, w)):.1f} ms CPU")


if __name__ == "__main__":
    main()
