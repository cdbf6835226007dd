"""The one place that runs Graphviz ``dot``: DOT sources in, SVG/PNG/PDF files out.

Without ``dot`` on the PATH the ``.dot`` sources are written instead and a :class:`ToolError`
says how to install Graphviz; with it, only the requested images are written (plus the ``.dot``
sources when asked to keep them).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from collections.abc import Callable, Mapping
from pathlib import Path

import graphviz

from ..contract import Merge
from ..errors import ToolError
from .dot import figures_for

FORMATS: tuple[str, ...] = ("svg", "png", "pdf")
LAYOUT_FORMATS: tuple[str, ...] = (*FORMATS, "json")  # json: node boxes and label places
_PDF_DATE = re.compile(rb"(/?CreationDate \(D:)(\d+)")
DOT_MISSING = "Graphviz 'dot' was not found; install it with: apt-get install -y graphviz"
DOT_TIMEOUT_S = 120


def find_dot() -> str | None:
    """The path of ``dot`` on the PATH, or None."""
    return shutil.which("dot")


def render_bytes(source: str, fmt: str, dot: str, name: str = "figure") -> bytes:
    """Run ``dot -T<fmt>`` on a DOT source; a failure is a :class:`ToolError`."""
    if fmt not in LAYOUT_FORMATS:
        raise ToolError(f"unknown figure format '{fmt}'", hint="use one of: " + ", ".join(FORMATS))
    env = {**os.environ, "SOURCE_DATE_EPOCH": "0"}  # no creation timestamps in PDF output
    try:
        done = subprocess.run(
            [dot, f"-T{fmt}"],
            input=source.encode("utf-8"),
            capture_output=True,
            env=env,
            timeout=DOT_TIMEOUT_S,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise ToolError(f"Graphviz 'dot' could not draw {name}: {exc}") from None
    if done.returncode != 0:
        why = done.stderr.decode("utf-8", "replace").strip().splitlines()
        raise ToolError(
            f"Graphviz 'dot' failed on {name} (exit {done.returncode})"
            + (f": {why[0]}" if why else "")
        )
    return _fixed_date(done.stdout) if fmt == "pdf" else done.stdout


def _fixed_date(pdf: bytes) -> bytes:
    """Replace the PDF creation date by a constant of the same length (offsets stay valid)."""
    epoch = b"19700101000000"
    return _PDF_DATE.sub(lambda m: m[1] + (epoch + b"0" * len(m[2]))[: len(m[2])], pdf)


def render_figures(
    figures: Mapping[str, graphviz.Digraph],
    out_dir: Path,
    fmt: str = "svg",
    keep_dot: bool = False,
    on_write: Callable[[Path], None] | None = None,
) -> list[Path]:
    """Write ``<stem>.<fmt>`` per figure into ``out_dir``; without dot write ``.dot`` and raise."""
    if fmt not in FORMATS:
        raise ToolError(f"unknown figure format '{fmt}'", hint="use one of: " + ", ".join(FORMATS))
    out_dir.mkdir(parents=True, exist_ok=True)
    dot = find_dot()
    written: list[Path] = []

    def write(path: Path, data: bytes) -> None:
        path.write_bytes(data)
        written.append(path)
        if on_write is not None:
            on_write(path)

    for stem, figure in figures.items():
        if dot is None or keep_dot:
            write(out_dir / f"{stem}.dot", figure.source.encode("utf-8"))
    if dot is None:
        raise ToolError(DOT_MISSING)
    for stem, figure in figures.items():
        write(out_dir / f"{stem}.{fmt}", render_bytes(figure.source, fmt, dot, stem))
    return written


def write_contracted_svg(merge: Merge, path: str | Path) -> None:
    """Draw the contracted graph (Fig 22) to ``path`` (format from its suffix, default SVG).

    Without ``dot``, writes the DOT source beside it (same stem, ``.dot``) and raises ToolError.
    """
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    if fmt not in FORMATS:
        fmt = "svg"
    figure = figures_for(merge, ["contracted"])["contracted"]
    dot = find_dot()
    if dot is None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.with_suffix(".dot").write_text(figure.source, encoding="utf-8")
        raise ToolError(DOT_MISSING)
    data = render_bytes(figure.source, fmt, dot, "the contracted graph")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)


__all__ = [
    "DOT_MISSING",
    "FORMATS",
    "LAYOUT_FORMATS",
    "ToolError",
    "find_dot",
    "render_bytes",
    "render_figures",
    "write_contracted_svg",
]
