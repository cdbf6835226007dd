"""The study's tables, built once from :class:`.results.StudyResults` as neutral :class:`Table`
objects: ``tables.txt`` prints them (:func:`render_tables`) and the report draws the same ones.
"""

from __future__ import annotations

from collections.abc import Sequence

from ..infer.metrics import HIGHER_IS_BETTER, KITTI_KEYS, LABELS, PAPER_KEYS
from . import paper_numbers as paper
from .ablation import ablation_table
from .convergence import runs_table
from .results import Claim, Method, Metrics, StudyResults
from .segtable import segmenter_table
from .stats import p_text, t_interval
from .tablemodel import (
    Cell,
    Column,
    Group,
    Row,
    Table,
    column,
    method_rows,
    metric_rows,
    render_text,
    signed_text,
)

PRIORS = ("constant", "row_mean", "mean_map")
TARGETS = {
    "exact": "exact ground truth",
    "lidar": "LIDAR-like sparse ground truth",
    "stereo": "stereo (post-processed) target",
}
PAPER_NOTE = "numbers from the paper, on real KITTI; not comparable, for orientation"


def run_columns(results: StudyResults, truth: str) -> list[Column]:
    """The study's runs (experiments), in study order."""
    return [column(m, truth) for m in results.runs.values()]


CLASS_PRIOR = "class_mean_map_"  # + the labels: the prior of a gray+seg run's labels


def margin_baselines(results: StudyResults, truth: str) -> list[Column]:
    """What a model must beat against ``truth``: the priors (the class-pixel ones of every kind
    of labels the study fed) and, except against the stereo target itself, SGBM
    post-processed (SGBM raw is scored on fewer pixels and left out)."""
    classes = sorted(k for k in results.baselines if k.startswith(CLASS_PRIOR))
    keys = [*PRIORS, *classes, *(("sgbm_post",) if truth != "stereo" else ())]
    return [column(results.baselines[k], truth) for k in keys if k in results.baselines]


def run_priors(results: StudyResults, run: Method, truth: str) -> list[Column]:
    """The priors a run is measured against: the label-blind ones and, for a gray+seg run, the
    class-pixel mean of the labels it was fed (it sees what the model sees)."""
    keys = list(PRIORS)
    if run.input == "gray+seg":
        keys.append(CLASS_PRIOR + (run.seg or results.seg))
    return [column(results.baselines[k], truth) for k in keys if k in results.baselines]


def experiment_table(results: StudyResults, truth: str, table_id: str, title: str) -> Table:
    """Tables 2 and 3: the experiments and the baselines against one truth."""
    columns = run_columns(results, truth) + margin_baselines(results, truth)
    table = Table(
        table_id,
        f"{title}, against the {TARGETS[truth]}",
        ["Metric", *(c.name for c in columns)],
        [Group("", metric_rows(columns, PAPER_KEYS))],
    )
    if len(results.settings.seeds) > 1:
        table.notes.append("Cells are mean ± standard deviation over the seeds.")
    return table


def margin(model: Metrics, bases: Sequence[Column], key: str) -> tuple[float | None, str]:
    """The model's margin over the strongest baseline on ``key`` (positive: the model is
    better) and that baseline's name."""
    present = [(b.mean[key], b.name) for b in bases if b.mean.get(key) is not None]
    value = model.get(key)
    if value is None or not present:
        return None, ""
    pick = max if HIGHER_IS_BETTER[key] else min
    best, name = pick(present, key=lambda p: p[0])  # type: ignore[arg-type,return-value]
    sign = 1.0 if HIGHER_IS_BETTER[key] else -1.0
    return sign * (value - best), name  # type: ignore[operator]


def _margin_rows(results: StudyResults, truth: str, bases: list[Column] | None = None) -> list[Row]:
    """One row per run: its margins over ``bases`` (None: over each run's own priors)."""
    rows = []
    for run in results.runs.values():
        col = column(run, truth)
        against = bases if bases is not None else run_priors(results, run, truth)
        cells = []
        for key in PAPER_KEYS:
            value, name = margin(col.mean, against, key)
            tone = "" if value is None else ("good" if value > 0 else "bad")
            cells.append(Cell(signed_text(key, value), tone=tone, note=name))
        rows.append(Row(col.name, cells))
    return rows


def margins_table(results: StudyResults, truth: str) -> Table:
    """Each model's margin over the strongest prior of each metric, one row per model, and its
    margin over stereo matching itself."""
    bases = margin_baselines(results, truth)
    priors = [b for b in bases if b.name != _label(results, "sgbm_post")]
    stereo = [b for b in bases if b.name == _label(results, "sgbm_post")]
    names = ", ".join(b.name for b in priors)
    if any(k.startswith(CLASS_PRIOR) for k in results.baselines):
        names += "; a class-pixel mean only for the runs fed its labels"
    title = f"Over the strongest prior of each metric ({names})"
    groups = [Group(title, _margin_rows(results, truth))]
    if stereo:
        groups.append(
            Group(f"Over stereo matching ({stereo[0].name})", _margin_rows(results, truth, stereo))
        )
    return Table(
        f"margins-{truth}",
        f"Margins over the baselines per metric, against the {TARGETS[truth]}",
        ["Model", *(LABELS[k] for k in PAPER_KEYS)],
        groups,
        ["Positive: the model is better; the name is the baseline it is measured against."],
    )


def _label(results: StudyResults, key: str) -> str | None:
    method = results.baselines.get(key)
    return method.label if method is not None else None


def stereo_table(results: StudyResults, truth: str, table_id: str) -> Table:
    """Table 4: SGBM raw and post against the best mono model and the priors."""
    stereo = [
        column(results.baselines[k], truth)
        for k in ("sgbm_raw", "sgbm_post")
        if k in results.baselines
    ]
    best = column(results.runs[results.best], truth)
    best = Column(f"{best.name} (best mono model)", best.mean, best.std)
    priors = [column(results.baselines[k], truth) for k in PRIORS if k in results.baselines]
    columns = [*stereo, best, *priors]
    table = Table(
        table_id,
        f"Table 4: stereo matching against the best mono model, against the {TARGETS[truth]}",
        ["Metric", *(c.name for c in columns)],
        [Group("", metric_rows(columns, PAPER_KEYS))],
    )
    for key in ("sgbm_raw", "sgbm_post"):
        method = results.baselines.get(key)
        if method is not None and method.coverage is not None:
            table.notes.append(
                f"{method.label} gives depth at {method.coverage:.1%} of the pixels."
            )
    return table


def kitti_table(results: StudyResults) -> Table:
    """Table 5: KITTI metrics of the best model and the baselines, the paper's rows below."""
    groups = []
    for truth in ("exact", "lidar"):
        best = column(results.runs[results.best], truth)
        columns = [Column(f"{best.name} (best model)", best.mean, best.std)]
        columns += margin_baselines(results, truth)
        groups.append(
            Group(f"Here, against the {TARGETS[truth]}", method_rows(columns, KITTI_KEYS))
        )
    cols = [Column(f"{name} [paper]", dict(values)) for name, values in paper.TABLE5.items()]
    groups.append(Group(f"The paper's Table 5: {PAPER_NOTE}", method_rows(cols, KITTI_KEYS)))
    header = ["Method", *(LABELS[k] for k in KITTI_KEYS)]
    return Table(
        "table5", "Table 5: KITTI metrics (metric depth) of the best model", header, groups
    )


def paper_metric_tables() -> list[Table]:
    """The paper's Tables 2-4 as printed there (for orientation)."""
    out = []
    for name, table_id, title in (
        ("TABLE2", "paper-table2", "Table 2 (LIDAR truth)"),
        ("TABLE3", "paper-table3", "Table 3 (stereo target)"),
        ("TABLE4", "paper-table4", "Table 4 (LIDAR truth)"),
    ):
        rows = getattr(paper, name)
        columns = [Column(str(col), dict(values)) for col, values in rows.items()]
        out.append(
            Table(
                table_id,
                f"{title} of the paper: {PAPER_NOTE}",
                ["Metric", *(c.name for c in columns)],
                [Group("", metric_rows(columns, PAPER_KEYS))],
                paper=True,
            )
        )
    return out


def evidence(c: Claim) -> str:
    """The interval, the tests and the sample of one claim, in words."""
    text = f"95 % CI [{c.low:+.2f}, {c.high:+.2f}] dB (hierarchical bootstrap)"
    if c.se is not None:
        share = f", {c.seed_share:.0%} of it from the seeds" if c.seed_share is not None else ""
        text += f"; SE {c.se:.2f} dB (df {c.df:.1f}{share}), p = {p_text(c.p_value)}"
        model = t_interval(c.difference or 0.0, c.se, c.df)
        if model is not None:
            text += f", model 95 % CI [{model[0]:+.2f}, {model[1]:+.2f}]"
        if c.kind == "comparable":
            text += (
                f", p(within ± {c.margin:g}) = {p_text(c.p_within)}, "
                f"p(beyond ± {c.margin:g}) = {p_text(c.p_beyond)}"
            )
    if c.p_seeds is not None:
        text += f"; seed sign-flip p = {p_text(c.p_seeds, c.p_seeds_resamples)}"
    return text + f"; {c.seeds} seed(s) × {c.images} images"


def power_text(c: Claim) -> str:
    """The minimum detectable effect against the effect of interest (or margin)."""
    if c.verdict == "skipped" or c.difference is None:
        return "-"
    if c.mde is None:
        return "unknown (one seed)"
    what = "margin" if c.kind == "comparable" else "effect"
    effect = c.effect if c.effect is not None else c.margin
    return f"{c.mde:.2f} dB ({what} of interest {effect:g})"


def claims_table(results: StudyResults) -> Table:
    """What this study found: each claim, the paper's wording and figure beside ours, the
    Holm-adjusted p, the minimum detectable effect and the verdict."""
    rows = []
    for c in results.claims:
        if c.verdict == "skipped" or c.difference is None:
            found = Cell("-", note=c.reason)
        else:
            note = evidence(c) + (f"; {c.reason}" if c.reason else "")
            found = Cell(f"{c.difference:+.2f} dB", note=note)
        compared = "-" if c.a == "-" else f"{c.a} − {c.b}"
        figure = paper.claim_figure(c.id)  # results of version 2 do not hold it
        shown = Cell(
            c.paper_figure or figure.paper_figure, note=c.why_differs or figure.why_differs
        )
        holm_p = "-" if not c.family else p_text(c.p_holm)
        tone = c.verdict.replace(" ", "-")
        cells = [
            Cell(f"“{c.paper}”" if c.paper else "-"),
            shown,
            Cell(compared),
            found,
            Cell(holm_p),
            Cell(power_text(c)),
            Cell(c.verdict, tone=tone),
        ]
        rows.append(Row(c.title + ("" if c.family else " (exploratory)"), cells))
    header = [
        "Claim",
        "The paper",
        "The paper's figure",
        "Compared",
        "Ours (PSNR, exact truth)",
        "Holm p",
        "MDE (80 % power)",
        "Verdict",
    ]
    return Table(
        "claims",
        "What this study found: the paper's claims, the seed the unit",
        header,
        [Group("", rows)],
        [CLAIMS_NOTE],
    )


CLAIMS_NOTE = (
    "The seed is the unit of replication: p from a crossed random-effects model (seeds and "
    "images random, Satterthwaite df); the interval from a hierarchical bootstrap (seeds, then "
    "images). Verdicts use Holm-adjusted p within the pre-registered family of the study file. "
    "Held when the interval excludes 0 in the claimed direction and Holm p < 0.05; "
    "contradicted when both hold the other way; 'comparable': held when the interval lies "
    "within ± the margin and the equivalence test (TOST) gives Holm p < 0.05, contradicted "
    "when it lies wholly outside and the test of a larger gap does. Otherwise underpowered "
    "when the minimum detectable effect at 80 % power exceeds the effect of interest (or the "
    "margin), else not established. The paper's figure is its own table's PSNR difference "
    "(real KITTI, LIDAR truth): for orientation, not comparable (docs/study.md)."
)


def all_tables(results: StudyResults) -> list[Table]:
    """Every table of ``tables.txt`` and of the report, in the report's order."""
    tables = [
        claims_table(results),
        margins_table(results, "exact"),
        margins_table(results, "lidar"),
        experiment_table(results, "exact", "table2-exact", "Table 2"),
        experiment_table(results, "lidar", "table2-lidar", "Table 2"),
        experiment_table(results, "stereo", "table3", "Table 3"),
        stereo_table(results, "exact", "table4-exact"),
        stereo_table(results, "lidar", "table4-lidar"),
        kitti_table(results),
    ]
    seg = segmenter_table(results)
    if seg is not None:
        tables.append(seg)
    if results.ablation is not None:
        tables.append(ablation_table(results))
    tables.append(runs_table(results))
    return tables


def render_tables(results: StudyResults) -> str:
    """``tables.txt``: every table as text, ``*`` marking the best of a row (or column)."""
    return "\n\n".join(render_text(t) for t in all_tables(results)) + "\n"
