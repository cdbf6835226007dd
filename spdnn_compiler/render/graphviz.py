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
from dataclasses import dataclass
from pathlib import Path

import graphviz

from ..contract import Merge
from ..errors import ToolError
from ..fileio import write_all
from .dotsource import contracted_dot

FORMATS: tuple[str, ...] = ("svg", "png", "pdf")
LAYOUT_FORMATS: tuple[str, ...] = (*FORMATS, "json")  # json: node boxes and label places
_PDF_DATE = re.compile(rb"(/?CreationDate \(D:)(\d+)")
DOT_MISSING = "Graphviz 'dot' was not found; install it with: apt-get install -y graphviz"
DOT_TIMEOUT_S = 120


@dataclass(frozen=True)
class DrawnFile:
    """One figure file to write; ``drawn`` is False when it is the DOT source (no ``dot``)."""

    path: Path
    data: bytes
    drawn: bool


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
    """Write ``<stem>.<fmt>`` per figure into ``out_dir``; without dot write ``.dot`` and raise.

    Every image is drawn in memory first and the files are written all or none.
    """
    if fmt not in FORMATS:
        raise ToolError(f"unknown figure format '{fmt}'", hint="use one of: " + ", ".join(FORMATS))
    dot = find_dot()
    files: dict[Path, bytes | str] = {}
    for stem, figure in figures.items():
        if dot is None or keep_dot:
            files[out_dir / f"{stem}.dot"] = figure.source
    if dot is not None:
        for stem, figure in figures.items():
            files[out_dir / f"{stem}.{fmt}"] = render_bytes(figure.source, fmt, dot, stem)
    written = write_all(files)
    if on_write is not None:
        for path in written:
            on_write(path)
    if dot is None:
        raise ToolError(DOT_MISSING)
    return written


def image_file(path: str | Path, source: str, name: str = "the contracted graph") -> DrawnFile:
    """What to write for one figure asked for at ``path`` (format from its suffix, default SVG):
    the image, or without ``dot`` the DOT source beside it (same stem, ``.dot``)."""
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    dot = find_dot()
    if dot is None:
        return DrawnFile(path.with_suffix(".dot"), source.encode("utf-8"), drawn=False)
    return DrawnFile(path, render_bytes(source, fmt if fmt in FORMATS else "svg", dot, name), True)


def write_contracted_svg(merge: Merge, path: str | Path) -> None:
    """Draw the contracted graph (Fig 22) to ``path`` (format from its suffix, default SVG).

    Without ``dot``, writes the DOT source beside it (same stem, ``.dot``) and raises ToolError.
    """
    image = image_file(path, contracted_dot(merge))
    write_all({image.path: image.data})
    if not image.drawn:
        raise ToolError(DOT_MISSING)


__all__ = [
    "DOT_MISSING",
    "FORMATS",
    "DrawnFile",
    "LAYOUT_FORMATS",
    "ToolError",
    "find_dot",
    "image_file",
    "render_bytes",
    "render_figures",
    "write_contracted_svg",
]
