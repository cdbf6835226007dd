"""``spdnnc report``: one self-contained HTML page from a study folder's ``results.json``.

The page holds the configuration and versions, the contracted graph, the loss curves, the depth
maps of the examples on one colour scale, the paper's Tables 2-5 computed on this study's data
(baselines beside the models, best value per row in bold), the ablation and the speed chart.
Every image is a ``data:`` URI and the page forbids any other source (Content-Security-Policy),
so it opens anywhere without a network. Every text taken from ``results.json`` is outside
text: the template escapes it (jinja2 autoescape) and the charts draw it without mathtext.
"""

from __future__ import annotations

import base64
import datetime as dt
import json
import math
import statistics
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jinja2
import numpy as np

from ...errors import DataError, Location, OutputError
from ...fileio import write_atomic
from ..infer.metrics import HIGHER_IS_BETTER, KITTI_KEYS, LABELS, METRIC_KEYS, PAPER_KEYS, _fmt
from . import paper_numbers as paper

RESULTS = "results.json"
FORMAT, VERSION = "spdnnc-study", 1
MAX_RESULTS_BYTES = 64 << 20
MAX_EMBED_BYTES = 32 << 20  # an SVG or PNG larger than this is not embedded
MAX_EXAMPLES = 12
TRUTHS = {"exact": "exact ground truth", "lidar": "LIDAR-like sparse ground truth"}
TARGETS = {**TRUTHS, "stereo": "stereo (post-processed) target"}
PAPER_NOTE = "numbers from the paper, on real KITTI; not comparable, for orientation"

Metrics = dict[str, float | None]


@dataclass(frozen=True)
class Cell:
    """One table cell: its text and whether it holds the best value of its row (or column)."""

    text: str
    best: bool = False


@dataclass(frozen=True)
class Row:
    """A table row: its name (first column) and its cells."""

    name: str
    cells: list[Cell]


@dataclass(frozen=True)
class Group:
    """Rows under a common heading (empty title: no heading row)."""

    title: str
    rows: list[Row]


@dataclass
class Table:
    """A table of the page; ``paper`` marks numbers copied from the paper."""

    id: str
    caption: str
    header: list[str]
    groups: list[Group]
    notes: list[str] = field(default_factory=list)
    paper: bool = False


@dataclass(frozen=True)
class Image:
    """An embedded picture (``src`` a data URI), or a note saying why it is missing."""

    caption: str
    src: str = ""
    note: str = ""


@dataclass(frozen=True)
class Column:
    """A method compared in a metric table: its name, mean metrics and std (None: one run)."""

    name: str
    mean: Metrics
    std: Metrics | None = None


# --- reading results.json --------------------------------------------------------------------


def load_study(study_dir: Path) -> dict[str, Any]:
    """The parsed ``results.json`` of a study folder; DataError if it is missing or no study."""
    path = Path(study_dir) / RESULTS
    where = Location(str(path))
    hint = "pass the --out folder of `spdnnc experiment run` (it holds results.json)"
    if not path.is_file():
        raise DataError("the folder holds no results.json of a study", where, hint=hint)
    try:
        if path.stat().st_size > MAX_RESULTS_BYTES:
            raise DataError(f"results.json is larger than {MAX_RESULTS_BYTES:,} bytes", where)
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DataError(f"cannot read the file ({exc.strerror})", where) from None
    except UnicodeDecodeError:
        raise DataError("the file is not UTF-8 text", where, hint=hint) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataError(
            f"the file is not valid JSON ({exc.msg})",
            Location(str(path), exc.lineno, exc.colno),
            hint="rerun `spdnnc experiment run`; it rewrites results.json",
        ) from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise DataError(
            f"the file is not the results of a study (no format {FORMAT!r})", where, hint=hint
        )
    if data.get("version") != VERSION:
        raise DataError(
            f"the results are in version {_text(data.get('version'), '?')} of the study format; "
            f"this spdnnc reads version {VERSION}",
            where,
            hint="rerun the study with this spdnnc, or report it with the spdnnc that ran it",
        )
    if not isinstance(data.get("runs"), dict):
        raise DataError("the results have no runs", where, hint=hint)
    return data


def _obj(value: Any) -> dict[str, Any]:
    """``value`` if it is a JSON object, else an empty one (missing parts are notes, not errors)."""
    return value if isinstance(value, dict) else {}


def _get(data: Any, *keys: str) -> Any:
    """``data[k1][k2]...`` or None where a level is missing or no object."""
    for key in keys:
        data = _obj(data).get(key)
    return data


def _num(value: Any) -> float | None:
    """A finite JSON number as float, else None."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _text(value: Any, default: str = "") -> str:
    """A JSON scalar as text (outside text: the template escapes it)."""
    if isinstance(value, str):
        return value
    if isinstance(value, bool) or value is None:
        return default if value is None else str(value).lower()
    if isinstance(value, int | float):
        return str(value)
    return default


def _metrics(value: Any) -> Metrics:
    """A metrics dict with every key (None where missing or not a number)."""
    return {key: _num(_obj(value).get(key)) for key in METRIC_KEYS}


def _has_values(metrics: Metrics) -> bool:
    """Whether any metric has a value."""
    return any(v is not None for v in metrics.values())


# --- tables ----------------------------------------------------------------------------------


def _better(a: float, b: float, key: str) -> bool:
    """Whether ``a`` is strictly better than ``b`` for metric ``key``."""
    return a > b if HIGHER_IS_BETTER[key] else a < b


def _f(value: float | None) -> float:
    """A value known to be present (NaN otherwise, which compares as never better)."""
    return math.nan if value is None else value


def best_flags(values: Sequence[float | None], key: str) -> list[bool]:
    """Which values are the best of ``key`` (all of a tie); none unless two are compared."""
    present = [v for v in values if v is not None]
    if len(present) < 2:
        return [False] * len(values)
    best = (max if HIGHER_IS_BETTER[key] else min)(present)
    return [v is not None and v == best for v in values]


def cell_text(key: str, mean: float | None, std: float | None = None) -> str:
    """A metric as printed: ``mean`` or ``mean ± std`` with the tables' digits."""
    if mean is not None and std is not None:
        return f"{_fmt(key, mean)} ± {_fmt(key, std)}"
    return _fmt(key, mean)


def metric_rows(columns: Sequence[Column], keys: Iterable[str]) -> list[Row]:
    """One row per metric, one cell per column, the best mean of each row marked."""
    rows = []
    for key in keys:
        means = [c.mean.get(key) for c in columns]
        flags = best_flags(means, key)
        cells = [
            Cell(cell_text(key, c.mean.get(key), (c.std or {}).get(key)), flag)
            for c, flag in zip(columns, flags, strict=True)
        ]
        rows.append(Row(LABELS[key], cells))
    return rows


def method_rows(columns: Sequence[Column], keys: Sequence[str]) -> list[Row]:
    """One row per method, one cell per metric, the best of each metric (column) marked."""
    flags = {k: best_flags([c.mean.get(k) for c in columns], k) for k in keys}
    return [
        Row(
            c.name,
            [Cell(cell_text(k, c.mean.get(k), (c.std or {}).get(k)), flags[k][i]) for k in keys],
        )
        for i, c in enumerate(columns)
    ]


def baseline_notes(
    models: Sequence[Column], baselines: Sequence[Column], keys: Sequence[str], truth: str
) -> list[str]:
    """A sentence for each model that does not beat a baseline on every metric."""
    notes = []
    for model in models:
        for base in baselines:
            compared = [
                k for k in keys if model.mean.get(k) is not None and base.mean.get(k) is not None
            ]
            worse = [k for k in compared if not _better(_f(model.mean[k]), _f(base.mean[k]), k)]
            if not worse:
                continue
            which = (
                f"on any of the {len(compared)} metrics"
                if len(worse) == len(compared)
                else f"on {', '.join(LABELS[k] for k in worse)} ({len(worse)} of {len(compared)})"
            )
            notes.append(
                f"{model.name} does not beat the baseline {base.name} against the {truth} {which}."
            )
    return notes


def _seed_values(run: Mapping[str, Any], truth: str) -> list[Metrics]:
    """The metrics of each seed of a run against ``truth`` (seeds without them left out)."""
    out = []
    for seed in _obj(run.get("seeds")).values():
        metrics = _metrics(_get(seed, "eval", truth))
        if _has_values(metrics):
            out.append(metrics)
    return out


def run_column(run_id: str, run: Mapping[str, Any], truth: str) -> Column:
    """A run's column: the runner's mean and std, or computed from the seeds when absent."""
    name = _text(run.get("label")) or run_id
    mean, std = _metrics(_get(run, "mean", truth)), _metrics(_get(run, "std", truth))
    if _has_values(mean):
        return Column(name, mean, std if _has_values(std) else None)
    seeds = _seed_values(run, truth)
    values = {k: [v for s in seeds if (v := s[k]) is not None] for k in METRIC_KEYS}
    mean = {k: statistics.fmean(vs) if vs else None for k, vs in values.items()}
    if len(seeds) < 2:
        return Column(name, mean)
    std = {k: statistics.stdev(vs) if len(vs) > 1 else None for k, vs in values.items()}
    return Column(name, mean, std)


def _runs(results: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """The study's runs (experiments) in study order, objects only."""
    return {str(k): v for k, v in _obj(results.get("runs")).items() if isinstance(v, dict)}


def _baselines(results: Mapping[str, Any], truth: str) -> list[Column]:
    """The baselines' columns against ``truth`` (those with values)."""
    cols = []
    for key, entry in _obj(results.get("baselines")).items():
        metrics = _metrics(_get(entry, "eval", truth))
        if _has_values(metrics):
            cols.append(Column(_text(_get(entry, "label")) or str(key), metrics))
    return cols


def _best_run(results: Mapping[str, Any]) -> tuple[str, dict[str, Any]] | None:
    """The run the runner named best (by exact-truth MSE), or None."""
    runs = _runs(results)
    best = results.get("best")
    return (best, runs[best]) if isinstance(best, str) and best in runs else None


def experiment_table(results: Mapping[str, Any], truth: str, table_id: str, title: str) -> Table:
    """Tables 2 and 3: the experiments and the baselines against one truth, paper metrics."""
    models = [run_column(k, r, truth) for k, r in _runs(results).items()]
    models = [m for m in models if _has_values(m.mean)]
    bases = _baselines(results, truth)
    columns = models + bases
    table = Table(
        table_id,
        f"{title}, against the {TARGETS[truth]}",
        ["Metric", *(c.name for c in columns)],
        [Group("", metric_rows(columns, PAPER_KEYS))],
    )
    if not models:
        table.notes.append(f"No run has metrics against the {TARGETS[truth]}.")
    if any(m.std is not None for m in models):
        table.notes.append("Cells are mean ± standard deviation over the seeds.")
    table.notes += baseline_notes(models, bases, PAPER_KEYS, TARGETS[truth])
    return table


def stereo_table(results: Mapping[str, Any], truth: str, table_id: str) -> Table:
    """Table 4: SGBM raw and post against the best mono model and the baselines."""
    stereo = _obj(results.get("stereo"))
    columns = []
    for key in ("raw", "post"):
        metrics = _metrics(_get(stereo, key, "eval", truth))
        if _has_values(metrics):
            columns.append(Column(_text(_get(stereo, key, "label")) or f"SGBM {key}", metrics))
    best = _best_run(results)
    models = []
    if best is not None:
        col = run_column(best[0], best[1], truth)
        models = (
            [Column(f"{col.name} (best mono model)", col.mean, col.std)]
            if _has_values(col.mean)
            else []
        )
    bases = _baselines(results, truth)
    columns += models + bases
    table = Table(
        table_id,
        f"Table 4: stereo matching against the best mono model, against the {TARGETS[truth]}",
        ["Metric", *(c.name for c in columns)],
        [Group("", metric_rows(columns, PAPER_KEYS))],
    )
    for key in ("raw", "post"):
        coverage = _num(_get(stereo, key, "coverage"))
        if coverage is not None:
            label = _text(_get(stereo, key, "label")) or f"SGBM {key}"
            table.notes.append(f"{label} gives depth at {coverage:.1%} of the pixels.")
    if not models:
        table.notes.append("The results name no best model.")
    table.notes += baseline_notes(models, bases, PAPER_KEYS, TARGETS[truth])
    return table


def kitti_table(results: Mapping[str, Any], paper: Any) -> Table:
    """Table 5: the KITTI metrics of the best model and the baselines, the paper's rows below."""
    header = ["Method", *(LABELS[k] for k in KITTI_KEYS)]
    groups, notes = [], []
    best = _best_run(results)
    for truth in TRUTHS:
        columns = []
        if best is not None:
            col = run_column(best[0], best[1], truth)
            if _has_values(col.mean):
                columns.append(Column(f"{col.name} (best model)", col.mean, col.std))
        columns += _baselines(results, truth)
        if columns:
            groups.append(
                Group(f"Here, against the {TRUTHS[truth]}", method_rows(columns, KITTI_KEYS))
            )
            notes += baseline_notes(
                columns[:1] if best else [], columns[1:], KITTI_KEYS, TRUTHS[truth]
            )
    rows = _paper_table(paper, "TABLE5")
    if rows:
        cols = [Column(str(name), _metrics(values)) for name, values in rows.items()]
        groups.append(Group(f"The paper's Table 5: {PAPER_NOTE}", method_rows(cols, KITTI_KEYS)))
    else:
        notes.append("The paper's Table 5 is not available in this spdnnc.")
    if best is None:
        notes.append("The results name no best model.")
    return Table(
        "table5", "Table 5: KITTI metrics (metric depth) of the best model", header, groups, notes
    )


def paper_metric_table(paper: Any, name: str, table_id: str, title: str) -> Table | None:
    """One of the paper's Tables 2-4 as printed there (for orientation), or None."""
    rows = _paper_table(paper, name)
    if not rows:
        return None
    columns = [Column(str(col), _metrics(values)) for col, values in rows.items()]
    return Table(
        table_id,
        f"{title} of the paper: {PAPER_NOTE}",
        ["Metric", *(c.name for c in columns)],
        [Group("", metric_rows(columns, PAPER_KEYS))],
        paper=True,
    )


def _paper_table(paper: Any, name: str) -> dict[str, Any]:
    """A table of ``paper_numbers`` (column -> metric -> value), empty if absent."""
    table = getattr(paper, name, None)
    return dict(table) if isinstance(table, Mapping) else {}


# --- pictures --------------------------------------------------------------------------------


def data_uri(data: bytes, mime: str) -> str:
    """A ``data:`` URI of the bytes (base64: only ``A-Za-z0-9+/=``, safe in an attribute)."""
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"


def _inside(study_dir: Path, relative: Any) -> Path | str:
    """The study file named by ``relative``, or a note why it cannot be shown.

    A name from results.json must stay inside the study folder (no absolute path, no ``..``
    out of it, no link out of it): the page embeds what it names.
    """
    if not isinstance(relative, str) or not relative:
        return "no file is named"
    root = study_dir.resolve()
    try:
        path = (root / relative).resolve()
    except (OSError, RuntimeError, ValueError):
        return f"the name {relative} cannot be resolved"
    if not path.is_relative_to(root):
        return f"{relative} is outside the study folder; it is not embedded"
    if not path.is_file():
        return f"{relative} is missing"
    try:
        if path.stat().st_size > MAX_EMBED_BYTES:
            return f"{relative} is larger than {MAX_EMBED_BYTES:,} bytes; it is not embedded"
    except OSError as exc:
        return f"{relative} cannot be read ({exc.strerror})"
    return path


def graph_image(study_dir: Path, results: Mapping[str, Any]) -> Image:
    """The contracted graph (Graphviz SVG) as an ``<img>``: an SVG there cannot run script."""
    caption = "The contracted graph of the merged model (the paper's Fig 22)"
    found = _inside(study_dir, _get(results, "model", "contracted_svg"))
    if isinstance(found, str):
        return Image(caption, note=f"No graph: {found}.")
    try:
        data = found.read_bytes()
    except OSError as exc:
        return Image(caption, note=f"No graph: it cannot be read ({exc.strerror}).")
    if b"<svg" not in data[:65536]:
        return Image(caption, note="No graph: the file named is not an SVG image.")
    return Image(caption, data_uri(data, "image/svg+xml"))


def _depth_image(study_dir: Path, relative: Any, caption: str) -> Image:
    """A 16-bit depth PNG (metres x 256) colour-coded on the page's one scale."""
    from ..data.io import read_png16
    from . import figures

    found = _inside(study_dir, relative)
    if isinstance(found, str):
        return Image(caption, note=found)
    try:
        return Image(caption, data_uri(figures.depth_png(read_png16(found)), "image/png"))
    except DataError as exc:
        return Image(caption, note=f"{relative}: {exc.message}")


def _input_image(study_dir: Path, relative: Any, caption: str) -> Image:
    """The input image (8- or 16-bit) as 8-bit gray."""
    from ..infer.predict import read_image
    from . import figures

    found = _inside(study_dir, relative)
    if isinstance(found, str):
        return Image(caption, note=found)
    try:
        gray = np.round(read_image(found) * 255).astype(np.uint8)
    except DataError as exc:
        return Image(caption, note=f"{relative}: {exc.message}")
    return Image(caption, data_uri(figures.gray_png(gray), "image/png"))


@dataclass(frozen=True)
class Example:
    """One row of depth maps (the paper's Figs 6-11): input, truths, one map per run."""

    name: str
    images: list[Image]


def examples(study_dir: Path, results: Mapping[str, Any]) -> list[Example]:
    """The example rows, in results order (at most MAX_EXAMPLES)."""
    runs = _runs(results)
    entries = results.get("examples")
    out = []
    for i, entry in enumerate(entries if isinstance(entries, list) else []):
        if i >= MAX_EXAMPLES:
            break
        entry = _obj(entry)
        preds = _obj(entry.get("predictions"))
        images = [
            _input_image(study_dir, entry.get("input"), "Input (gray)"),
            _depth_image(study_dir, entry.get("truth"), "Ground truth"),
            _depth_image(study_dir, entry.get("stereo"), "Stereo target (SGBM post)"),
        ]
        for run_id, run in runs.items():
            label = _text(run.get("label")) or run_id
            if run_id in preds:
                images.append(_depth_image(study_dir, preds[run_id], label))
            else:
                images.append(Image(label, note="no prediction for this example"))
        out.append(Example(_text(entry.get("name")) or f"example {i + 1}", images))
    return out


def _history(rows: Any) -> list[dict[str, float]]:
    """A run's per-epoch history as numbers (NaN where a loss is missing)."""
    out = []
    for row in rows if isinstance(rows, list) else []:
        epoch = _num(_obj(row).get("epoch"))
        if epoch is None:
            continue
        losses = {k: _num(row.get(k)) for k in ("train_loss", "val_loss")}
        out.append({"epoch": epoch, **{k: math.nan if v is None else v for k, v in losses.items()}})
    return out


def loss_charts(results: Mapping[str, Any]) -> list[Image]:
    """One loss chart per experiment (a curve pair per seed) and one for the ablation."""
    from ..plots import loss_curves
    from .figures import chart_text

    charts = []
    for run_id, run in _runs(results).items():
        label = _text(run.get("label")) or run_id
        curves = {
            chart_text(f"seed {seed}"): hist
            for seed, entry in _obj(run.get("seeds")).items()
            if (hist := _history(_obj(entry).get("history")))
        }
        if curves:
            png = loss_curves(curves, title=chart_text(label))
            caption = f"{label}: training (solid) and validation (dashed) loss"
            charts.append(Image(caption, data_uri(png, "image/png")))
        else:
            charts.append(Image(label, note=f"{label} has no training history."))
    networks = _obj(_get(results, "ablation", "networks"))
    curves = {
        chart_text(str(k)): h
        for k, v in networks.items()
        if (h := _history(_obj(v).get("history")))
    }
    if curves:
        png = loss_curves(curves, title="Ablation: each network alone")
        caption = "Ablation: each network alone, training (solid) and validation (dashed) loss"
        charts.append(Image(caption, data_uri(png, "image/png")))
    return charts


# --- ablation and speed ----------------------------------------------------------------------


def _count(value: Any, scale: float = 1.0, digits: int = 0) -> str:
    """A count or duration as text ("-" when missing)."""
    number = _num(value)
    if number is None:
        return "-"
    return f"{number / scale:,.{digits}f}"


@dataclass
class Ablation:
    """The ablation section: its table, bar chart and sentences."""

    table: Table
    chart: Image
    lines: list[str]


MERGED = "SPDNN (merged)"


def ablation(results: Mapping[str, Any]) -> Ablation | None:
    """Each network alone against the merged model (None when the study ran no ablation)."""
    data = _obj(results.get("ablation"))
    networks = {str(k): _obj(v) for k, v in _obj(data.get("networks")).items() if str(k) != MERGED}
    if not networks:
        return None
    entries = {**networks, MERGED: _obj(data.get("merged"))}
    step = _obj(data.get("step_time"))
    per_net = _obj(step.get("per_network"))
    metrics = {name: _metrics(_get(e, "eval", "exact")) for name, e in entries.items()}
    flags = {k: best_flags([m[k] for m in metrics.values()], k) for k in PAPER_KEYS}
    rows = []
    for i, (name, entry) in enumerate(entries.items()):
        step_s = per_net.get(name) if name in networks else step.get("merged_seconds")
        cells = [Cell(_fmt(k, metrics[name][k]), flags[k][i]) for k in PAPER_KEYS]
        cells += [
            Cell(_count(entry.get("parameters"))),
            Cell(_count(entry.get("flops"), 1e9, 3)),
            Cell(_count(entry.get("samples_per_s"), 1.0, 1)),
            Cell(_count(entry.get("train_seconds"), 1.0, 1)),
            Cell(_count(step_s, 1.0, 4)),
        ]
        rows.append(Row(name, cells))
    setting = _text(data.get("setting")) or "exp2"
    label = _text(_get(results, "runs", setting, "label")) or setting
    header = ["Network", *(LABELS[k] for k in PAPER_KEYS), "Parameters", "GFLOPs", "Samples/s",
              "Train time (s)", "Step (s)"]  # fmt: skip
    caption = f"SPDNN against its parts, in the setting of {label}, against the exact ground truth"
    table = Table("ablation", caption, header, [Group("", rows)])
    lines = []
    merged_rmse = metrics[MERGED]["rmse"]
    alone = {n: v for n in networks if (v := metrics[n]["rmse"]) is not None}
    if merged_rmse is not None and alone:
        beaten = sum(merged_rmse < v for v in alone.values())
        best_name = min(alone, key=alone.__getitem__)
        lines.append(
            f"The merged model has a lower exact-truth RMSE ({_fmt('rmse', merged_rmse)}) than "
            f"{beaten} of the {len(alone)} networks alone; the best network alone is "
            f"{best_name} ({_fmt('rmse', alone[best_name])})."
        )
    else:
        lines.append("The exact-truth RMSE of the merged model or of the networks is missing.")
    merged_s, separate_s = _num(step.get("merged_seconds")), _num(step.get("separate_seconds"))
    ratio = _num(step.get("ratio"))
    if ratio is None and merged_s is not None and separate_s:
        ratio = merged_s / separate_s
    if merged_s is not None and separate_s is not None and ratio is not None:
        batch, repeats = _text(step.get("batch"), "?"), _text(step.get("repeats"), "?")
        verdict = "met" if ratio <= 0.5 else "not met"
        lines.append(
            f"One training step on the same batch of {batch} (median of {repeats} repeats, "
            f"warm-up excluded): merged {merged_s:.4f} s, the {len(networks)} networks one after "
            f"another {separate_s:.4f} s; ratio {ratio:.3f} (goal ≤ 0.5: {verdict})."
        )
    else:
        lines.append("The step-time comparison was not measured.")
    values = {name: metrics[name]["rmse"] for name in entries}
    caption = "Exact-truth RMSE of each network alone and of the merged model (red)"
    if any(v is not None for v in values.values()):
        from .figures import bar_chart

        refs = [
            (b.name, v) for b in _baselines(results, "exact") if (v := b.mean["rmse"]) is not None
        ]
        png = bar_chart(
            values, ylabel="RMSE (exact truth, lower is better)", highlight=MERGED, references=refs
        )
        chart = Image(caption, data_uri(png, "image/png"))
    else:
        chart = Image(caption, note="No RMSE to draw.")
    return Ablation(table, chart, lines)


def speed(results: Mapping[str, Any], paper: Any) -> tuple[Image, list[str]]:
    """The speed chart (the paper's Fig 12) and its sentences."""
    entries: list[tuple[str, float, str]] = []
    table1 = _paper_table(paper, "STEREO_SECONDS_PER_MP")
    for name, value in table1.items():
        if (seconds := _num(value)) is not None and seconds > 0:
            entries.append((f"{name} (paper's Table 1)", seconds, "paper"))
    paper_model = float(paper.PAPER_MODEL_SECONDS_PER_MP)
    entries.append(("SPDNN, the paper (i7-2600 CPU)", paper_model, "paper model"))
    lines = []
    model = _obj(results.get("speed"))
    backend = _text(model.get("backend"), "?")
    seconds = _num(model.get("model_seconds_per_megapixel"))
    if seconds is not None and seconds > 0:
        entries.append((f"SPDNN here ({backend})", seconds, "here"))
        fps = _num(model.get("model_fps"))
        rate = f", {fps:.1f} images/s." if fps is not None else "."
        lines.append(f"SPDNN here ({backend}, batch 1): {seconds:.4g} s/MP{rate}")
    else:
        lines.append("The model's speed was not measured.")
    sgbm = _num(_get(results, "stereo", "seconds_per_megapixel"))
    if sgbm is not None and sgbm > 0:
        entries.append(("SGBM here (raw + post)", sgbm, "here"))
        lines.append(f"SGBM here (matching and post-processing one pair): {sgbm:.4g} s/MP.")
    else:
        lines.append("The stereo matcher's speed was not measured.")
    from .figures import speed_chart

    png = speed_chart(entries)
    caption = (
        "Seconds per megapixel, log scale (the paper's Fig 12): red measured here, blue the "
        "paper's model, gray the stereo methods of the paper's Table 1"
    )
    return Image(caption, data_uri(png, "image/png")), lines


# --- the page --------------------------------------------------------------------------------


def _pairs(value: Any) -> list[tuple[str, str]]:
    """A JSON object's items as (key, text) pairs; nested values as compact JSON."""
    out = []
    for key, item in _obj(value).items():
        text = json.dumps(item) if isinstance(item, dict | list) else _text(item, "null")
        out.append((str(key), text))
    return out


def run_rows(results: Mapping[str, Any]) -> list[Row]:
    """One row per (run, seed): epochs, training time, speed and the last losses."""
    rows = []
    for run_id, run in _runs(results).items():
        label = _text(run.get("label")) or run_id
        for seed, entry in _obj(run.get("seeds")).items():
            entry = _obj(entry)
            hist = _history(entry.get("history"))
            last = hist[-1] if hist else {}
            cells = [
                Cell(_text(run.get("input"), "-")),
                Cell(_text(run.get("target"), "-")),
                Cell(str(seed)),
                Cell(str(len(hist))),
                Cell(_count(entry.get("train_seconds"), 1.0, 1)),
                Cell(_count(entry.get("samples_per_s"), 1.0, 1)),
                Cell(_fmt("mse", _num(last.get("train_loss")))),
                Cell(_fmt("mse", _num(last.get("val_loss")))),
            ]
            rows.append(Row(label, cells))
    return rows


_ENV = jinja2.Environment(
    loader=jinja2.PackageLoader("spdnn_compiler", "templates"),
    autoescape=True,
    undefined=jinja2.StrictUndefined,
    trim_blocks=True,
    lstrip_blocks=True,
    keep_trailing_newline=True,
)


def render_report(study_dir: Path, results: Mapping[str, Any], now: dt.datetime) -> str:
    """The HTML page of a loaded study."""
    from ... import __version__
    from .figures import colour_bar

    tables = [
        experiment_table(results, "exact", "table2-exact", "Table 2"),
        experiment_table(results, "lidar", "table2-lidar", "Table 2"),
        experiment_table(results, "stereo", "table3", "Table 3"),
        stereo_table(results, "exact", "table4-exact"),
        stereo_table(results, "lidar", "table4-lidar"),
        kitti_table(results, paper),
    ]
    paper_tables = [
        t
        for t in (
            paper_metric_table(paper, "TABLE2", "paper-table2", "Table 2 (LIDAR truth)"),
            paper_metric_table(paper, "TABLE3", "paper-table3", "Table 3 (stereo target)"),
            paper_metric_table(paper, "TABLE4", "paper-table4", "Table 4 (LIDAR truth)"),
        )
        if t is not None
    ]
    best = _best_run(results)
    speed_image, speed_lines = speed(results, paper)
    context = {
        "study": _text(results.get("study")) or "(unnamed)",
        "study_file": _text(results.get("study_file"), "-"),
        "study_yaml": _text(results.get("study_yaml")),
        "date": now.astimezone(dt.UTC).strftime("%Y-%m-%d %H:%M:%S UTC"),
        "settings": _pairs(results.get("settings")),
        "versions": _pairs(results.get("versions")),
        "data": _pairs(results.get("data")),
        "model": _pairs(results.get("model")),
        "best": (_text(best[1].get("label")) or best[0]) if best else None,
        "graph": graph_image(study_dir, results),
        "loss_charts": loss_charts(results),
        "run_header": [
            "Run",
            "Input",
            "Target",
            "Seed",
            "Epochs",
            "Train time (s)",
            "Samples/s",
            "Last train loss",
            "Last val. loss",
        ],  # fmt: skip
        "run_rows": run_rows(results),
        "examples": examples(study_dir, results),
        "colour_bar": data_uri(colour_bar(), "image/png"),
        "tables": tables,
        "paper_tables": paper_tables,
        "paper_note": PAPER_NOTE,
        "ablation": ablation(results),
        "speed_image": speed_image,
        "speed_lines": speed_lines,
        "generator": f"spdnnc {__version__}",
    }
    return _ENV.get_template("report.html.j2").render(**context)


def write_report(study_dir: Path, output: Path, *, now: dt.datetime | None = None) -> Path:
    """Write the report of the study in ``study_dir`` to ``output`` (atomically); its path.

    DataError when ``study_dir`` holds no study's results.json; OutputError when ``output``
    cannot be written or is the results file itself. Apart from the date (``now``, default the
    current time) the same folder gives the same bytes.
    """
    study_dir, output = Path(study_dir), Path(output)
    results = load_study(study_dir)
    if output.resolve() == (study_dir / RESULTS).resolve():
        raise OutputError(
            "the report would overwrite the study's results.json",
            Location(str(output)),
            hint="write the report to another file",
        )
    html = render_report(study_dir, results, now or dt.datetime.now(dt.UTC))
    return write_atomic(output, html)
