"""Write the figures of README.md and docs/ from the committed result files, never by hand.

    .venv/bin/python tools/readme_figures.py          # rewrite the marked sections
    .venv/bin/python tools/readme_figures.py --check  # exit 1 if any section is stale

A section is the text between ``<!-- figures:NAME -->`` and ``<!-- /figures:NAME -->``; NAME
picks the function below (the study's sections: tools/paper_figures.py) that renders it from its
result file. A section whose file is not there yet says so.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from paper_figures import paper, paper_cost

from spdnn_compiler.runtime.infer.benchfile import BenchFile
from spdnn_compiler.runtime.model.shiprecord import SegmenterRecord, ShippedRecord, read_record
from spdnn_compiler.runtime.model.toolrecords import (
    LedgerRow,
    StepProfile,
    SweepRecord,
    TrainLedger,
    TrainSpeedRecord,
)

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = ("README.md", "docs/training.md", "docs/study.md")
SECTION = re.compile(r"(<!-- figures:([a-z0-9\-]+) -->\n)(.*?)(<!-- /figures:\2 -->)", re.S)
T = TypeVar("T")


def _read(read: Callable[[Path], T], path: str) -> T | None:
    """The committed record ``path``, validated by ``read``; None when it is not there yet."""
    file = ROOT / path
    return read(file) if file.is_file() else None


def sweep(path: str = "results/sweep/sweep.json") -> str:
    record = _read(SweepRecord.read, path)
    if record is None:
        return "(not measured yet: run tools/recipe_sweep.py)\n"
    lines = [
        f"{record.limit} training samples, {record.epochs} epochs each, seed 0; `{record.command}`",
        "",
        "| recipe | best epoch | train time (s) | test PSNR | SSIM | δ<1.25 | Abs Rel |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in record.results:
        lines.append(f"| {r.recipe} | {r.best_epoch} | {r.seconds:.0f} | {r.cells()} |")
    return "\n".join(lines) + "\n"


def train_speed(path: str = "results/bench/train_speed.json", shipped_line: bool = True) -> str:
    record = _read(TrainSpeedRecord.read, path)
    if record is None:
        return "(not measured yet: run benchmarks/train_speed.py --json results/bench/...)\n"
    warmups = record.warmup_seconds
    lines = [
        f"{record.cpu or 'the CPU was not recorded'}; "
        f"{record.threads} threads, batch {record.batch_size}, load average "
        f"{record.load_before:.2f} before and {record.load_after:.2f} after "
        f"(`{record.command}`)",
        "",
        "| path | samples/s | × before |" + (" warm-up epoch (s) |" if warmups else ""),
        "|---|---|---|" + ("---|" if warmups else ""),
    ]
    for name, rate in record.rates.items():
        warm = (f" {warmups[name]:.0f} |" if name in warmups else " — |") if warmups else ""
        lines.append(f"| {name} | {rate:.1f} | {rate / record.rates['before']:.2f} |{warm}")
    shipped = _read(ShippedRecord.read, "weights/paper-gray.json") if shipped_line else None
    if shipped is not None:
        rate = shipped.epochs * shipped.data.train / shipped.train_seconds
        lines += [
            "",
            f"The shipped paper-gray run ({shipped.precision}, batch "
            f"{shipped.recipe.batch_size}, data loading included, on a machine "
            f"shared with other work) averaged {rate:.1f} samples/s over its epochs "
            "(`weights/paper-gray.json`).",
        ]
    return "\n".join(lines) + "\n"


def train_ledger(path: str = "results/bench/train_ledger-avx2.json") -> str:
    """The throughput ledger of benchmarks/train_speed.py: per path, per model and in all."""
    record = _read(TrainLedger.read, path)
    if record is None:
        return "(not measured yet: run benchmarks/train_speed.py --json " + path + ")\n"
    paths = record.paths
    base = paths["before"].model_samples_per_s
    lines = [
        f"{record.cpu}; {record.threads} threads, batch {record.batch_size}, "
        f"{record.limit} training samples an epoch, best of {record.rounds} rounds; matmul "
        f"best {max(record.matmul_gflops):.0f} GFLOP/s; load average "
        f"{record.load_before:.2f} before and {record.load_after:.2f} after "
        f"(`{record.command}`)",
        "",
        "| path | models | per model (samples/s) | in all | GFLOP/s | of matmul | × before |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, row in paths.items():
        lines.append(
            f"| {name} | {row.models:.0f} | {row.samples_per_s_per_model:.1f} | "
            f"{row.model_samples_per_s:.1f} | {row.gflops:.1f} | "
            f"{row.fraction_of_matmul:.2f} | {row.model_samples_per_s / base:.2f} |"
        )
    return "\n".join(lines + _ledger_goals(paths, base)) + "\n"


def _ledger_goals(paths: dict[str, LedgerRow], base: float) -> list[str]:
    """The fp32 goals of the multi-seed issue, judged from the ledger's own rows."""
    step, epoch = paths.get("step fp32"), paths.get("fp32")
    four = paths.get("fp32 seeds 4")
    if step is None or epoch is None or four is None:
        return []
    other = 1 - epoch.model_samples_per_s / step.model_samples_per_s
    return [
        "",
        f"fp32 goals: the step at {step.fraction_of_matmul:.2f} of the matmul rate (goal 0.4), "
        f"the epoch's non-step work {other:.0%} of it (goal below 20 %), `--seeds` K = 4 at "
        f"{four.model_samples_per_s / base:.2f}× the plain loop's model-samples/s (goal 2× "
        "on an fp32-only CPU).",
    ]


def step_profile(path: str = "results/bench/step_profile-avx2.json") -> str:
    """The training step's profile of benchmarks/step_profile.py: phases against the kernels'
    ceiling, then the levers and page faults (:func:`_step_levers`)."""
    r = _read(StepProfile.read, path)
    if r is None:
        return "(not measured yet: run benchmarks/step_profile.py --json " + path + ")\n"
    lines = [
        f"{r.cpu}; {r.threads} threads, batch {r.batch_size}, {r.rounds} interleaved rounds; "
        f"matmul best {max(r.matmul_gflops):.0f} GFLOP/s; load average {r.load_before:.2f} "
        f"before and {r.load_after:.2f} after (`{r.command}`)",
        "",
        "| part of the step | best (ms) | median (ms) | share of the step |",
        "|---|---:|---:|---:|",
    ]
    alone = {"SSIM term alone (forward and backward)": r.ssim_term}
    alone[f"ceiling: the {r.convs} convolutions alone, forward and backward"] = r.ceiling
    alone["their forward alone"] = r.ceiling_forward
    for name, t in {**r.phases, "**step**": r.step, **alone}.items():
        share = "" if t.share is None else f"{t.share:.0%}"
        lines.append(f"| {name} | {t.best_s * 1e3:.1f} | {t.median_s * 1e3:.1f} | {share} |")
    ops = ", ".join(f"{o.name.removeprefix('aten::')} {o.share:.0%}" for o in r.top_ops[:6])
    copies = ", ".join(f"{o.name.removeprefix('aten::')} {o.share:.1%}" for o in r.copies[:2])
    lines += [
        "",
        f"The step: {r.samples_per_s:.1f} samples/s, {r.gflops:.1f} GFLOP/s, "
        f"{r.fraction_of_matmul:.2f} of the matmul rate; the kernels' ceiling "
        f"{r.ceiling_samples_per_s():.1f} samples/s, the step at {r.fraction_of_ceiling:.2f} "
        f"of it. Top ops by self CPU time: {ops}; copies made by {copies}. Census: "
        + ", ".join(f"{k} {v}" for k, v in r.census.items())
        + ".",
    ]
    return "\n".join(lines + _step_levers(r)) + "\n"


def _step_levers(r: StepProfile) -> list[str]:
    """The levers against the default step, the page faults, and why bf16 has no row."""
    lines = [
        "",
        "| lever | × default, best | × default, median | of matmul | weights after 2 steps |",
        "|---|---:|---:|---:|---|",
    ]
    for name, v in r.levers.items():
        same = "bit-identical" if v.identical_weights else f"{v.max_weight_difference:.0e} off"
        lines.append(
            f"| {name} | {v.speedup_best:.2f} | {v.speedup_median:.2f} | "
            f"{v.fraction_of_matmul:.2f} | {same} |"
        )
    faults = r.faults if "as started" in r.faults else {}  # the other rows are against it
    for name, f in faults.items():
        base = faults["as started"]
        env = " ".join(f"`{k}={v}`" for k, v in f.env.items()) or "the environment as it is"
        lines.append(
            f"| page faults, {name} ({env}): {f.faults_per_step:,.0f} a step (child processes) "
            f"| {base.step.best_s / f.step.best_s:.2f} | {base.step.median_s / f.step.median_s:.2f}"
            " | | the same (the allocator's setting) |"
        )
    return lines + (["", r.bf16_skipped + "."] if r.bf16_skipped else [])


def weights() -> str:
    every = [read_record(p) for p in sorted((ROOT / "weights").glob("*.json"))]
    records = [r for r in every if isinstance(r, ShippedRecord)]
    segmenters = [r for r in every if isinstance(r, SegmenterRecord)]
    if not records:
        return "(no shipped model yet)\n"
    return depth_table(records) + "".join(segmenter_table(r) for r in segmenters)


def depth_table(records: list[ShippedRecord]) -> str:
    """The shipped depth models on their test splits, one table per data folder, each beside
    the baselines of that folder's test split."""
    tables = []
    for folder in sorted({r.data.folder for r in records}):
        group = [r for r in records if r.data.folder == folder]
        rows = {f"**{r.name}** ({r.input} → {r.target})": r.model_test for r in group}
        lines = [
            f"| on the test split of `{folder}` ({group[0].data.test} scenes) | PSNR (dB) | "
            "SSIM | δ<1.25 | Abs Rel | RMSE (m) |",
            "|---|---|---|---|---|---|",
        ]
        for name, m in {**rows, **group[0].baselines}.items():
            lines.append(
                f"| {name} | {m['psnr']:.2f} | {m['ssim']:.3f} | {m['a1']:.3f} | "
                f"{m['abs_rel']:.3f} | {m['rmse_m']:.2f} |"
            )
        tables.append("\n".join(lines) + "\n")
    return "\n".join(tables)


def segmenter_table(record: SegmenterRecord) -> str:
    """The shipped segmenter on its test split beside its class priors."""
    lines = [
        "",
        f"**{record.name}** ({record.input} → {len(record.classes)} classes), on its test split:",
        "",
        "| | mIoU | pixel accuracy |",
        "|---|---|---|",
    ]
    for name, m in {"model": record.model_test, **record.baselines}.items():
        lines.append(f"| {name} | {m['miou']:.3f} | {m['pixel_accuracy']:.3f} |")
    return "\n".join(lines) + "\n"


def bench(path: str = "results/bench/paper.json") -> str:
    record = _read(BenchFile.read, path)
    if record is None:
        return f"(not measured yet: spdnnc bench ... --json {path})\n"
    meta = record.meta
    mm = meta.matmul
    lines = [
        f"{meta.clock}; matmul best {mm.best_gflops:.1f} GFLOP/s (median "
        f"{mm.median_gflops:.1f}); load average {meta.load_before:.2f} before, "
        f"{meta.load_after:.2f} after; best of {meta.repeats} interleaved rounds "
        f"(`{path}`)",
        "",
        "| backend | precision | batch | fps best | fps median | spread | of matmul |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for r in record.records:
        lines.append(
            f"| {r.backend} | {r.precision} | {r.batch} | {r.fps:.1f} | "
            f"{r.fps_median:.1f} | {r.spread:.0%} | "
            f"{r.fraction_of_matmul:.2f} |"
        )
    lines.append("")
    for name, goal in meta.goals.items():
        verdict = "met" if goal.met else f"missed by {goal.goal - goal.fraction_of_matmul:.3f}"
        lines.append(
            f"- {name} goal (batch 1 ≥ {goal.goal} of matmul): {goal.backend} "
            f"{goal.fraction_of_matmul:.3f}, {verdict}"
        )
    return "\n".join(lines) + "\n"


RENDER: dict[str, Callable[[], str]] = {
    "sweep": sweep,
    "losses": lambda: sweep("results/sweep/losses.json"),
    "train-speed": train_speed,
    "train-speed-avx2": lambda: train_speed("results/bench/train_speed-avx2.json", False),
    "train-ledger": train_ledger,
    "step-profile": step_profile,
    "weights": weights,
    "bench": bench,
    "paper": paper,
    "paper-cost": paper_cost,
    "bench-2threads": lambda: bench("results/bench/paper-2threads.json"),
}


def rewrite(text: str) -> str:
    def section(match: re.Match[str]) -> str:
        render = RENDER.get(match.group(2))
        body = render() if render else match.group(3)
        return match.group(1) + body + match.group(4)

    return SECTION.sub(section, text)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if a section is stale")
    args = parser.parse_args()
    stale = []
    for name in DOCUMENTS:
        path = ROOT / name
        if not path.is_file():
            continue
        text = path.read_text()
        new = rewrite(text)
        if new != text:
            stale.append(name)
            if not args.check:
                path.write_text(new)
    if args.check and stale:
        print("stale figures in: " + ", ".join(stale) + " (run tools/readme_figures.py)")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
