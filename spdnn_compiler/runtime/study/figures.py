"""The report's pictures as PNG bytes: colour-coded depth, a colour bar, bar and speed charts.

Depth uses the runtime's one colour map (:mod:`..data.colour`, as ``spdnnc predict``): red
near, blue far on one fixed 0-80 m scale, so every map of a page is on the same scale. Charts
are drawn with the one matplotlib set-up of :mod:`..plots` (Agg, no ``Software`` tag: same
data, same bytes).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..data.camera import MAX_DEPTH
from ..data.colour import INVALID_RGB, colour_depth, lut
from ..data.io import encode_png
from ..plots import legend_outside, png_bytes, pyplot

_CONTROL = re.compile(r"[\x00-\x1f\x7f]")
MAX_LABEL = 48  # characters of a name drawn into a chart


def chart_text(text: str) -> str:
    """Outside text made safe to draw with matplotlib: no mathtext, no hidden legend entry.

    ``$`` starts mathtext (a malformed formula raises), a leading ``_`` hides a legend entry,
    control characters break the layout; long names are cut.
    """
    text = _CONTROL.sub(" ", str(text))
    if len(text) > MAX_LABEL:
        text = text[: MAX_LABEL - 1] + "…"
    text = text.replace("$", r"\$")
    return (" " + text) if text.startswith("_") else text


def depth_png(depth: np.ndarray, max_depth: float = MAX_DEPTH) -> bytes:
    """PNG bytes of :func:`colour_depth`."""
    return encode_png(colour_depth(depth, value_range=(0.0, max_depth)))


ERROR_SCALE = 20.0  # metres of absolute error at the top of the error maps' scale


def error_png(pred: np.ndarray, truth: np.ndarray, scale: float = ERROR_SCALE) -> bytes:
    """PNG bytes of |pred - truth| in metres (black 0, bright ``scale`` m or more; inferno
    colours), gray where the truth has no depth."""
    truth = np.asarray(truth, dtype=np.float64)
    valid = np.isfinite(truth) & (truth > 0)
    error = np.where(valid, np.abs(np.asarray(pred, dtype=np.float64) - truth), 0.0)
    rgb = lut("inferno")[np.round(np.clip(error / scale, 0.0, 1.0) * 255).astype(np.uint8)]
    rgb[~valid] = INVALID_RGB
    return encode_png(rgb)


def gray_png(gray: np.ndarray) -> bytes:
    """PNG bytes of an 8-bit gray image."""
    return encode_png(np.ascontiguousarray(gray, dtype=np.uint8))


def colour_bar(max_depth: float = MAX_DEPTH) -> bytes:
    """A horizontal colour bar in metres (near = red on the left, far = blue on the right)."""
    plt = pyplot()
    ramp = lut("jet")[np.round(np.linspace(1.0, 0.0, 256) * 255).astype(np.uint8)]
    ramp = ramp[None, :].repeat(12, axis=0)  # (12, 256, 3)
    fig, ax = plt.subplots(figsize=(6.0, 0.8), dpi=100)
    ax.imshow(ramp, aspect="auto", extent=(0.0, max_depth, 0.0, 1.0))
    ax.set_yticks([])
    ax.set_xticks(np.linspace(0.0, max_depth, 5))
    ax.set_xlabel("depth (m); gray: no depth")
    return png_bytes(fig)


ROW_INCHES = 0.3  # height of one bar's row: the labels (8 pt) never overlap


def bar_figure(
    values: Mapping[str, float | None],
    *,
    xlabel: str,
    title: str = "",
    highlight: str | None = None,
    references: Sequence[tuple[str, float]] = (),
    errors: Mapping[str, float | None] | None = None,
) -> Any:
    """Horizontal bars, one row per name (None is left empty) with its value written at the
    end, ``highlight`` in a second colour, ``errors`` as whiskers; each of the ``references``
    (label, value) a vertical line in the legend. The axis starts 1 unit below the smallest
    value, so differences of a few tenths stay visible. Returns the matplotlib figure."""
    plt = pyplot()
    names = list(values)
    present = [v for v in values.values() if v is not None] + [v for _, v in references]
    start = (min(present) - 1.0) if present else 0.0
    widths = [(v - start) if v is not None else 0.0 for v in values.values()]
    spread = [((errors or {}).get(n) or 0.0) for n in names]
    colours = ["C3" if n == highlight else "C0" for n in names]
    fig, ax = plt.subplots(figsize=(7.0, ROW_INCHES * len(names) + 1.4), dpi=100)
    y = range(len(names))
    ax.barh(y, widths, left=start, color=colours, xerr=spread, capsize=2, ecolor="0.3")
    ax.set_yticks(y, [chart_text(n) for n in names], fontsize=8)
    ax.invert_yaxis()  # the first name on top
    for i, value in enumerate(values.values()):
        if value is not None:
            ax.text(value + spread[i], i, f" {value:.2f}", va="center", fontsize=7)
    for k, (label, value) in enumerate(references):
        style, colour = ("--", ":", "-.", "-")[k % 4], ("k", "C2", "C4", "C1")[k % 4]
        ax.axvline(value, color=colour, linestyle=style, linewidth=1, label=chart_text(label))
    if references:
        legend_outside(ax)
    ax.set_xlabel(chart_text(xlabel))
    ax.set_xlim(left=start)
    ax.grid(True, axis="x", alpha=0.3)
    ax.set_axisbelow(True)
    if title:
        ax.set_title(chart_text(title))
    return fig


def bar_chart(values: Mapping[str, float | None], **options: Any) -> bytes:
    """PNG bytes of :func:`bar_figure`."""
    return png_bytes(bar_figure(values, **options))


SPEED_COLOURS = {"paper": "0.6", "paper model": "C0", "here": "C3"}


def speed_chart(entries: Sequence[tuple[str, float, str]]) -> bytes:
    """Seconds per megapixel on a log scale, one bar per (name, s/MP, kind) as the paper's Fig 12;
    kind is ``paper`` (its Table 1, gray), ``paper model`` (blue) or ``here`` (measured, red)."""
    plt = pyplot()
    rows = sorted(entries, key=lambda e: e[1])
    fig, ax = plt.subplots(figsize=(7.0, 0.28 * len(rows) + 1.2), dpi=100)
    y = range(len(rows))
    ax.barh(y, [r[1] for r in rows], color=[SPEED_COLOURS[r[2]] for r in rows])
    ax.set_yticks(y, [chart_text(r[0]) for r in rows], fontsize=8)
    ax.set_xscale("log")
    ax.set_xlabel("seconds per megapixel (log scale)")
    ax.set_axisbelow(True)
    ax.grid(True, axis="x", which="major", alpha=0.3)
    for i, (_, seconds, _) in enumerate(rows):
        ax.text(seconds, i, f" {seconds:.3g}", va="center", fontsize=7)
    ax.set_xlim(right=max(r[1] for r in rows) * 8)  # room for the value labels
    return png_bytes(fig)
