"""Target quality at 160x528: synth N scenes, make targets, print ``data stats`` figures.

Usage: python benchmarks/target_quality.py [--count 20] [--seed 0] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from spdnn_compiler.runtime.data.stats import dataset_quality, format_report, report_figures
from spdnn_compiler.runtime.data.synth import generate
from spdnn_compiler.runtime.data.targets import make_dataset_targets
from spdnn_compiler.runtime.workers import default_jobs


def main() -> None:
    """Render, make targets, report raw vs post quality and the target speed."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--keep", type=Path, default=None, help="folder to keep the data set in")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = args.keep or Path(tmp) / "ds"
        jobs = default_jobs()
        generate(root, args.count, args.seed, (160, 528), jobs=jobs)
        start = time.perf_counter()
        make_dataset_targets(root, jobs=jobs)
        rate = args.count / (time.perf_counter() - start)
        report = dataset_quality(root)
        print(format_report(report))
        print(f"targets: {rate:.1f} samples/s with {jobs} workers")
        figures = report_figures(report)
        print(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
