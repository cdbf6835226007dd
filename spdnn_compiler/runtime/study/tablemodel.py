"""One neutral table model, rendered as text (``tables.txt``) and as HTML (the report's template),
so the two cannot drift: every table of a study is built once, as a :class:`Table`.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from dataclasses import dataclass, field

from ..infer.metrics import HIGHER_IS_BETTER, LABELS, format_value
from .results import Method, Metrics

TONES = ("", "good", "bad", "held", "not-established", "underpowered", "contradicted", "skipped")


@dataclass(frozen=True)
class Cell:
    """One cell: its text, whether it is the best of its row (or column), and a tone (colour)."""

    text: str
    best: bool = False
    tone: str = ""
    note: str = ""  # a second, smaller line (HTML) or a parenthesis (text)


@dataclass(frozen=True)
class Row:
    """A row: its name (first column) and its cells."""

    name: str
    cells: list[Cell]


@dataclass(frozen=True)
class Group:
    """Rows under a common heading (empty title: no heading row)."""

    title: str
    rows: list[Row]


@dataclass
class Table:
    """A table; ``paper`` marks numbers copied from the paper."""

    id: str
    caption: str
    header: list[str]
    groups: list[Group]
    notes: list[str] = field(default_factory=list)
    paper: bool = False


def best_flags(values: Sequence[float | None], key: str) -> list[bool]:
    """Which values are the best of metric ``key`` (all of a tie); none unless two compete."""
    present = [v for v in values if v is not None]
    if len(present) < 2:
        return [False] * len(values)
    best = (max if HIGHER_IS_BETTER[key] else min)(present)
    return [v is not None and v == best for v in values]


def metric_text(key: str, mean: float | None, std: float | None = None) -> str:
    """A metric as printed: ``mean`` or ``mean ± std`` with the tables' digits."""
    if mean is not None and std is not None:
        return f"{format_value(key, mean)} ± {format_value(key, std)}"
    return format_value(key, mean)


def signed_text(key: str, value: float | None) -> str:
    """A difference of metric ``key`` with its sign (``+0.52``)."""
    if value is None:
        return "-"
    text = format_value(key, abs(value))
    return ("+" if value >= 0 else "−") + text


def count_text(value: float | None, scale: float = 1.0, digits: int = 0) -> str:
    """A count or duration as text ("-" when missing)."""
    return "-" if value is None else f"{value / scale:,.{digits}f}"


def _cell_text(cell: Cell) -> str:
    text = cell.text + ("*" if cell.best else "")
    return f"{text} ({cell.note})" if cell.note else text


TEXT_WIDTH = 44  # characters of a text cell before it wraps


def _wrapped(cells: list[str]) -> list[list[str]]:
    """A row as one or more text lines, long cells wrapped."""
    parts = [textwrap.wrap(c, TEXT_WIDTH) or [""] if len(c) > TEXT_WIDTH else [c] for c in cells]
    height = max(len(p) for p in parts)
    return [[p[i] if i < len(p) else "" for p in parts] for i in range(height)]


def render_text(table: Table) -> str:
    """The table as aligned plain text: caption, header, rows (``*`` marks the best, long cells
    wrap), notes."""
    width = len(table.header)
    lines: list[list[str] | str] = [list(table.header)]  # a str: a group's heading
    for group in table.groups:
        if group.title:
            lines.append(f"[{group.title}]")
        for row in group.rows:
            cells = [row.name, *(_cell_text(c) for c in row.cells)]
            lines += _wrapped((cells + [""] * width)[:width])
    grid = [line for line in lines if isinstance(line, list)]
    widths = [max(len(line[j]) for line in grid) for j in range(width)]
    prose = {j for j in range(width) if widths[j] >= TEXT_WIDTH - 8}  # wrapped text: flush left
    out = [table.caption]
    for i, line in enumerate(lines):
        if isinstance(line, str):
            out.append(line)
            continue
        parts = [
            c.ljust(w) if j == 0 or j in prose else c.rjust(w)
            for j, (c, w) in enumerate(zip(line, widths, strict=True))
        ]
        out.append("  ".join(parts).rstrip())
        if i == 0:
            out.append("  ".join("-" * w for w in widths))
    out += table.notes
    return "\n".join(out)


@dataclass(frozen=True)
class Column:
    """A method in a metric table: its name, mean metrics and std (None: one value)."""

    name: str
    mean: Metrics
    std: Metrics | None = None


def column(method: Method, truth: str, name: str | None = None) -> Column:
    """A method's column against ``truth``."""
    return Column(name or method.label, method.mean(truth), method.std(truth))


def metric_rows(columns: Sequence[Column], keys: Sequence[str]) -> list[Row]:
    """One row per metric, one cell per column, the best mean of each row marked."""
    rows = []
    for key in keys:
        flags = best_flags([c.mean.get(key) for c in columns], key)
        cells = [
            Cell(metric_text(key, c.mean.get(key), (c.std or {}).get(key)), flag)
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
            [Cell(metric_text(k, c.mean.get(k), (c.std or {}).get(k)), flags[k][i]) for k in keys],
        )
        for i, c in enumerate(columns)
    ]
