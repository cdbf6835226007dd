"""How the compiler scales: many networks (10, 100, 1000 random 30-layer chain specs), and one
long chain (1,000 to 32,000 layers in one spec).

Prints the CPU time per size (load + validate + build + contract + shapes + emit, best of 3),
the ratio to the previous size and the time per input layer. The compiler is single-threaded, so
on an idle machine its CPU time is its wall time, and on a busy one CPU time is not inflated by
waiting for a core. Every stage is one O(V+E) pass, so 10x the networks should cost about 10x and
the time per layer should stay flat, for many networks and for one long chain alike.

    .venv/bin/python benchmarks/merge_scaling.py [--sizes 10 100 1000] [--layers 30]
        [--chains 1000 2000 4000 8000 16000 32000]
"""

from __future__ import annotations

import argparse
import random
import tempfile
import time
from pathlib import Path

from spdnn_compiler.emit import emit_model
from spdnn_compiler.pipeline import compile_paths

POOLS = (1, 2, 4, 8)


def random_chain(rng: random.Random, name: str, layers: int) -> str:
    """A valid chain spec: 3×3/5×5/1×1 convs at pooling 1-8, now and then a dense layer pair."""
    lines = [
        f"name: {name}",
        "input: {channels: 1, height: 80, width: 264}",
        "defaults: {filters: 8}",
    ]
    lines.append("layers:")
    i = 0
    while i < layers:
        if layers - i >= 3 and rng.random() < 0.05:  # dense bottleneck viewed back at 8P
            lines += ["  - 30F", "  - 2640F", "  - 3C8P"]  # 2640 = 8 × 10 × 33
            i += 3
            continue
        kernel = rng.choice((1, 3, 3, 5))
        pool = rng.choice(POOLS)
        lines.append(f"  - {kernel}C{pool}P" if pool > 1 else f"  - {kernel}C")
        i += 1
    return "\n".join(lines) + "\n"


def time_merge(paths: list[Path]) -> tuple[float, int]:
    """CPU seconds to compile and emit; contracted node count."""
    start = time.process_time()
    compiled = compile_paths(paths)
    emit_model(compiled.merge.contracted, list(compiled.specs))
    return time.process_time() - start, len(compiled.merge.contracted.nodes)


def main() -> None:
    """Run the sizes and print a table for many networks, then one for one long chain."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=[10, 100, 1000])
    parser.add_argument("--layers", type=int, default=30)
    parser.add_argument(
        "--chains", type=int, nargs="*", default=[1000, 2000, 4000, 8000, 16000, 32000]
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    args = parser.parse_args()
    rng = random.Random(args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        if args.sizes:
            print(
                f"{'networks':>8} {'layers':>7} {'contracted':>10} {'seconds':>8} {'ratio':>6}",
                end="",
            )
            print(f" {'us/layer':>8}")
            previous = None
            for size in args.sizes:
                paths = []
                for i in range(size):
                    path = Path(tmp) / f"s{size}_{i}.yaml"
                    path.write_text(random_chain(rng, f"net{i}", args.layers), encoding="utf-8")
                    paths.append(path)
                seconds, nodes = min(time_merge(paths) for _ in range(args.repeat))
                ratio = f"{seconds / previous:.1f}x" if previous else "-"
                per_layer = seconds / (size * args.layers) * 1e6
                row = f"{size:>8} {size * args.layers:>7} {nodes:>10} {seconds:>8.3f} {ratio:>6}"
                print(f"{row} {per_layer:>8.1f}")
                previous = seconds
        if args.chains:
            if args.sizes:
                print()
            print(f"{'one chain':>9} {'seconds':>8} {'ratio':>6} {'us/layer':>8} {'vs first':>8}")
            previous, first = None, None
            for layers in args.chains:
                path = Path(tmp) / f"chain{layers}.yaml"
                path.write_text(random_chain(rng, "chain", layers), encoding="utf-8")
                seconds, _ = min(time_merge([path]) for _ in range(args.repeat))
                per_layer = seconds / layers * 1e6
                first = first or per_layer
                ratio = f"{seconds / previous:.1f}x" if previous else "-"
                print(
                    f"{layers:>9} {seconds:>8.3f} {ratio:>6} {per_layer:>8.1f} "
                    f"{per_layer / first:>7.2f}x"
                )
                previous = seconds


if __name__ == "__main__":
    main()
