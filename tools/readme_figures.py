"""Write the figures of README.md and docs/ from the committed result files, never by hand.

    .venv/bin/python tools/readme_figures.py          # rewrite the marked sections
    .venv/bin/python tools/readme_figures.py --check  # exit 1 if any section is stale

A section is the text between ``<!-- figures:NAME -->`` and ``<!-- /figures:NAME -->``; NAME
picks the function below that renders it from its result file. A section whose file is not
there yet says so.
"""

from __future__ import annotations

import argparse
import functools
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from spdnn_compiler.runtime.model.shiprecord import ShippedRecord
from spdnn_compiler.runtime.model.toolrecords import (
    LedgerRow,
    SweepRecord,
    TrainLedger,
    TrainSpeedRecord,
)

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = ("README.md", "docs/training.md", "docs/study.md")
SECTION = re.compile(r"(<!-- figures:([a-z0-9\-]+) -->\n)(.*?)(<!-- /figures:\2 -->)", re.S)
T = TypeVar("T")


def _load(path: str) -> Any:
    file = ROOT / path
    return json.loads(file.read_text()) if file.is_file() else None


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


def weights() -> str:
    records = [ShippedRecord.read(p) for p in sorted((ROOT / "weights").glob("*.json"))]
    if not records:
        return "(no shipped model yet)\n"
    rows = {f"**{r.name}** ({r.input} → {r.target})": r.model_test for r in records}
    baselines = records[0].baselines
    lines = [
        "| on the test split | PSNR (dB) | SSIM | δ<1.25 | Abs Rel | RMSE (m) |",
        "|---|---|---|---|---|---|",
    ]
    for name, m in {**rows, **baselines}.items():
        lines.append(
            f"| {name} | {m['psnr']:.2f} | {m['ssim']:.3f} | {m['a1']:.3f} | "
            f"{m['abs_rel']:.3f} | {m['rmse_m']:.2f} |"
        )
    return "\n".join(lines) + "\n"


def bench(path: str = "results/bench/paper.json") -> str:
    record = _load(path)
    if record is None:
        return f"(not measured yet: spdnnc bench ... --json {path})\n"
    meta = record["meta"]
    mm = meta["matmul"]
    lines = [
        f"{meta['clock']}; matmul best {mm['best_gflops']:.1f} GFLOP/s (median "
        f"{mm['median_gflops']:.1f}); load average {meta['load_before']:.2f} before, "
        f"{meta['load_after']:.2f} after; best of {meta['repeats']} interleaved rounds "
        f"(`{path}`)",
        "",
        "| backend | precision | batch | fps best | fps median | spread | of matmul |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for r in record["records"]:
        lines.append(
            f"| {r['backend']} | {r['precision']} | {r['batch']} | {r['fps']:.1f} | "
            f"{r['fps_median']:.1f} | {r['spread']:.0%} | "
            f"{r['fraction_of_matmul']:.2f} |"
        )
    lines.append("")
    for name, goal in meta["goals"].items():
        verdict = (
            "met" if goal["met"] else f"missed by {goal['goal'] - goal['fraction_of_matmul']:.3f}"
        )
        lines.append(
            f"- {name} goal (batch 1 ≥ {goal['goal']} of matmul): {goal['backend']} "
            f"{goal['fraction_of_matmul']:.3f}, {verdict}"
        )
    return "\n".join(lines) + "\n"


def _evidence(claim: Any) -> str:
    from spdnn_compiler.runtime.study.stats import p_text, t_interval

    if claim.verdict == "skipped" or claim.difference is None:
        return f"- ({claim.reason})"
    text = f"{claim.difference:+.2f} dB [{claim.low:+.2f}, {claim.high:+.2f}]"
    if claim.se is None:
        return text + ", one seed: no seed-level test"
    text += f", p = {p_text(claim.p_value)} (df {claim.df:.1f})"
    model = t_interval(claim.difference, claim.se, claim.df)
    if model is not None:
        text += f", model CI [{model[0]:+.2f}, {model[1]:+.2f}]"
    if claim.kind == "comparable":  # the verdict rests on the equivalence tests
        text += (
            f", p(within ± {claim.margin:g}) = {p_text(claim.p_within)}, "
            f"p(beyond ± {claim.margin:g}) = {p_text(claim.p_beyond)}"
        )
    return text


def _power(claim: Any) -> str:
    from spdnn_compiler.runtime.study.tables import power_text

    return power_text(claim).replace(" (effect of interest ", " (of interest ")


@functools.cache
def _study(path: str) -> tuple[Any, str]:
    """A study folder's results (read once for all its sections), or None and why not."""
    from spdnn_compiler.errors import SpdnnError
    from spdnn_compiler.runtime.study.resultsfile import read_results

    try:
        return read_results(ROOT / path), ""
    except SpdnnError as error:
        return None, error.message


def _earlier(results: Any) -> list[str]:
    """A line when the study file has changed (beyond comments) since the results were made."""
    import yaml

    current = ROOT / results.study_file
    if not current.is_file():
        return []
    if yaml.safe_load(current.read_text()) == yaml.safe_load(results.study_yaml):
        return []
    return [
        f"These results come from an earlier version of `{results.study_file}` (the "
        "results.json keeps that file's text); `make paper` makes them anew for this "
        "one.",
        "",
    ]


def paper(path: str = "results/paper") -> str:
    """The study's claims with their intervals and verdicts, as the report states them."""
    results, problem = _study(path)
    if results is None:
        return f"(no study of this version in `{path}`: {problem}; run `make paper`)\n"
    d = results.data
    lines = [
        *_earlier(results),
        f"`{path}/results.json`: {d.train} training, {d.val} validation and {d.test} test "
        f"scenes, seeds {results.settings.get('seeds')}; differences in test PSNR on exact "
        "truth, a − b, with the 95 % hierarchical bootstrap interval (seeds, then images) and "
        "the crossed random-effects p and t interval (model CI; seeds and images random, "
        "Satterthwaite df); the verdict "
        "uses Holm's p within the pre-registered family and the minimum detectable effect (MDE) "
        "at 80 % power:",
        "",
        "| claim | the paper's figure | compared | ours [95 % CI], p | Holm p | MDE | verdict |",
        "|---|---|---|---|---|---|---|",
    ]
    from spdnn_compiler.runtime.study.paper_numbers import claim_figure
    from spdnn_compiler.runtime.study.stats import p_text

    for c in results.claims:
        compared = "-" if c.a == "-" else f"{c.a} − {c.b}"
        figure = c.paper_figure or claim_figure(c.id)["paper_figure"]
        holm_p = p_text(c.p_holm) if c.family else "(exploratory)"
        lines.append(
            f"| {c.title} | {figure} | {compared} | {_evidence(c)} | {holm_p} | {_power(c)} | "
            f"**{c.verdict}** |"
        )
    rows = dict(_cost_rows(results))
    trained = [t for records in rows.values() for t in records]
    converged = sum(t.converged for t in trained)
    total = sum(t.train_seconds for t in trained)
    last = results.seconds / 60
    settings = results.settings
    runs = rows.get(EXPERIMENTS, [])
    lines += [
        "",
        f"Schedule: at most {settings.get('epochs')} epochs, early-stopped with "
        f"patience {settings.get('patience')}. {converged} of {len(trained)} training "
        f"runs converged by the rule ({sum(t.converged for t in runs)} of the {len(runs)} "
        "experiment runs; docs/study.md has them by kind); training "
        f"{total / 60:.0f} min summed over the runs; the study's last invocation took "
        f"{last:.0f} min (less than the whole when it reused runs an earlier one "
        "finished).",
    ]
    lines += [*_margins(results), ""]
    seg = results.segmenter
    if seg is not None:
        own, test = seg.own_test or {}, seg.depth_data.get("test") or {}
        nan = float("nan")
        lines.append(
            f"The segmenter ({seg.parameters:,} parameters, {seg.train} scenes): mIoU "
            f"{own.get('miou', nan):.3f} on its own test split, "
            f"{test.get('miou', nan):.3f} on the depth data's test split."
        )
    return "\n".join(lines) + "\n"


def _margins(results: Any) -> list[str]:
    """Each run's margin over the strongest prior of PSNR, SSIM and δ (the report's rule: a
    gray+seg run's priors include the class-pixel mean of its labels), and its PSNR margin
    over the stronger stereo baseline."""
    from spdnn_compiler.runtime.study.tablemodel import column
    from spdnn_compiler.runtime.study.tables import margin, margin_baselines, run_priors

    labels = {m.label for m in results.baselines.values() if m.kind == "stereo"}
    stereo = [b for b in margin_baselines(results, "exact") if b.name in labels]
    keys = (("psnr", "PSNR (dB)"), ("ssim", "SSIM"), ("a1", "δ<1.25"))
    lines = [
        "",
        "Each run's margin over the strongest prior baseline of each metric (exact truth; the "
        "prior named after each margin; a gray+seg run also against the class-pixel mean of "
        "its labels when the study measured it) and, in PSNR, over stereo matching:",
        "",
        "| run | " + " | ".join(n for _, n in keys) + " | PSNR over stereo (dB) |",
        "|---|---:|---:|---:|---:|",
    ]
    for run in results.runs.values():
        col, priors = column(run, "exact"), run_priors(results, run, "exact")
        gaps = [margin(col.mean, priors, k) for k, _ in keys]
        gaps.append(margin(col.mean, stereo, "psnr"))
        shown = ("–" if g is None else f"{g:+.3f} ({name})" for g, name in gaps)
        lines.append(f"| {col.name} | " + " | ".join(shown) + " |")
    return lines


EXPERIMENTS = "the experiments (runs)"
KINDS = {
    "part": "the parts alone, epoch-matched",
    "compute": "the parts, compute-matched",
    "wide": "the widened network",
    "warm": "the warm start",
}


def _cost_rows(results: Any) -> list[tuple[str, list[Any]]]:
    """(what, its training records) for every trained kind of a study."""
    from spdnn_compiler.runtime.study.convergence import trained_methods

    def records(methods: Any) -> list[Any]:
        return [s.training for m in methods for s in m.seeds.values() if s.training is not None]

    runs = list(results.runs.values())
    ablation = [m for _, m in trained_methods(results) if all(m is not r for r in runs)]
    rows = [(EXPERIMENTS, records(runs))]
    rows += [
        (name, records([m for m in ablation if m.kind == kind])) for kind, name in KINDS.items()
    ]
    if results.segmenter is not None:
        rows.append(("the segmenter", [results.segmenter.training]))
    return [(name, recs) for name, recs in rows if recs]


def paper_cost(path: str = "results/paper") -> str:
    """Where the study's training time went, from its results.json."""
    results, _ = _study(path)
    if results is None:
        return "(no study of this version yet: run `make paper`)\n"
    lines = [
        *_earlier(results),
        f"Measured (`{path}/results.json`, {results.versions.get('cpu_count')} CPUs, "
        f"{results.versions.get('threads')} threads):",
        "",
        "| trained | runs | converged | epochs run | training (min) |",
        "|---|---:|---:|---:|---:|",
    ]
    total = 0.0
    for name, recs in _cost_rows(results):
        seconds = sum(t.train_seconds for t in recs)
        total += seconds
        lines.append(
            f"| {name} | {len(recs)} | {sum(t.converged for t in recs)} | "
            f"{sum(len(t.history) for t in recs)} | {seconds / 60:.1f} |"
        )
    lines.append(f"| all | | | | {total / 60:.1f} |")
    return "\n".join(lines) + "\n"


RENDER: dict[str, Callable[[], str]] = {
    "sweep": sweep,
    "losses": lambda: sweep("results/sweep/losses.json"),
    "train-speed": train_speed,
    "train-speed-avx2": lambda: train_speed("results/bench/train_speed-avx2.json", False),
    "train-ledger": train_ledger,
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
