"""The study's sections of README.md and docs/ (``paper``, ``paper-cost``), rendered from a study
folder's ``results.json`` as the report states them; ``tools/readme_figures.py`` writes them.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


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
        f"scenes, seeds {results.settings.seeds}; differences in test PSNR on exact "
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
        figure = c.paper_figure or claim_figure(c.id).paper_figure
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
        f"Schedule: at most {settings.epochs} epochs, early-stopped with "
        f"patience {settings.patience}. {converged} of {len(trained)} training "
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
        f"Measured (`{path}/results.json`, {results.versions.cpu_count} CPUs, "
        f"{results.versions.threads} threads):",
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
