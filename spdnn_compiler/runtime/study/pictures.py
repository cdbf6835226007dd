"""The report's pictures: every one a ``data:`` URI of a file inside the study folder.

A name from results.json is outside text: it must stay inside the study folder (no absolute
path, no ``..``, no link out of it) and under a size cap, or the page shows a note instead.
"""

from __future__ import annotations

import base64
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import DataError
from ..data.io import read_png16
from ..infer.predict import read_image
from .figures import depth_png, error_png, gray_png
from .results import StudyResults

MAX_EMBED_BYTES = 32 << 20  # an SVG or PNG larger than this is not embedded
MAX_EXAMPLES = 12


@dataclass(frozen=True)
class Image:
    """An embedded picture (``src`` a data URI), or a note saying why it is missing; ``anchor``
    names a thumbnail that opens at full size on the page."""

    caption: str
    src: str = ""
    note: str = ""
    anchor: str = ""


def data_uri(data: bytes, mime: str) -> str:
    """A ``data:`` URI of the bytes (base64: only ``A-Za-z0-9+/=``, safe in an attribute)."""
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"


def inside(study_dir: Path, relative: str | None) -> Path | str:
    """The study file named by ``relative``, or a note why it cannot be shown."""
    if not relative:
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


def graph_image(study_dir: Path, results: StudyResults) -> Image:
    """The contracted graph (Graphviz SVG) as an ``<img>``: an SVG there cannot run script."""
    caption = "The contracted graph of the merged model (the paper's Fig 22)"
    found = inside(study_dir, results.model.contracted_svg)
    if isinstance(found, str):
        return Image(caption, note=f"No graph: {found}.")
    try:
        data = found.read_bytes()
    except OSError as exc:
        return Image(caption, note=f"No graph: it cannot be read ({exc.strerror}).")
    if b"<svg" not in data[:65536]:
        return Image(caption, note="No graph: the file named is not an SVG image.")
    return Image(caption, data_uri(data, "image/svg+xml"))


def _depth(study_dir: Path, relative: str) -> np.ndarray | str:
    """A 16-bit depth PNG in metres, or a note."""
    found = inside(study_dir, relative)
    if isinstance(found, str):
        return found
    try:
        return read_png16(found)
    except DataError as exc:
        return f"{relative}: {exc.message}"


def _depth_image(study_dir: Path, relative: str, caption: str, anchor: str) -> Image:
    """A depth map colour-coded on the page's one scale."""
    depth = _depth(study_dir, relative)
    if isinstance(depth, str):
        return Image(caption, note=depth)
    return Image(caption, data_uri(depth_png(depth), "image/png"), anchor=anchor)


def _error_image(
    study_dir: Path, pred: str, truth: np.ndarray | str, caption: str, anchor: str
) -> Image:
    """|prediction - truth| in metres, beside the prediction."""
    depth = _depth(study_dir, pred)
    if isinstance(depth, str) or isinstance(truth, str):
        return Image(caption, note=depth if isinstance(depth, str) else "no ground truth")
    if depth.shape != truth.shape:
        return Image(caption, note="the prediction and the truth differ in size")
    return Image(caption, data_uri(error_png(depth, truth), "image/png"), anchor=anchor)


def _input_image(study_dir: Path, relative: str, caption: str, anchor: str) -> Image:
    """The input image (8- or 16-bit) as 8-bit gray."""
    found = inside(study_dir, relative)
    if isinstance(found, str):
        return Image(caption, note=found)
    try:
        gray = np.round(read_image(found) * 255).astype(np.uint8)
    except DataError as exc:
        return Image(caption, note=f"{relative}: {exc.message}")
    return Image(caption, data_uri(gray_png(gray), "image/png"), anchor=anchor)


@dataclass(frozen=True)
class ExampleRow:
    """One row of depth maps (the paper's Figs 6-11): input, truths, each run and its error."""

    name: str
    images: list[Image]


def example_rows(study_dir: Path, results: StudyResults) -> list[ExampleRow]:
    """The example rows, in results order (at most MAX_EXAMPLES); each thumbnail opens at full
    size on the page, each prediction has its error map beside it."""
    out = []
    for i, entry in enumerate(results.examples[:MAX_EXAMPLES]):
        tag = f"ex{i}"
        truth = _depth(study_dir, entry.truth)
        images = [
            _input_image(study_dir, entry.input, "Input (gray)", f"{tag}-input"),
            _depth_image(study_dir, entry.truth, "Ground truth", f"{tag}-truth"),
            _depth_image(study_dir, entry.stereo, "Stereo target (SGBM post)", f"{tag}-stereo"),
        ]
        for j, (run_id, run) in enumerate(results.runs.items()):
            pred = entry.predictions.get(run_id)
            if pred is None:
                images.append(Image(run.label, note="no prediction for this example"))
                continue
            images.append(_depth_image(study_dir, pred, run.label, f"{tag}-r{j}"))
            images.append(
                _error_image(study_dir, pred, truth, f"{run.label}: |error|", f"{tag}-e{j}")
            )
        out.append(ExampleRow(entry.name, images))
    return out
