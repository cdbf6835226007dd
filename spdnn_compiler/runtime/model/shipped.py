"""Shipped models: trained checkpoints in ``weights/``, each taken by name (``paper-gray``).

``weights/NAME.pt`` is an ordinary checkpoint (weights, config and spec; no optimizer state),
``weights/NAME.json`` its record (how it was made, test metrics against every baseline,
photometric invariance) and ``weights/NAME.md`` the model card written from that record
(``tools/model_card.py``). The folder is package data, ``spdnn_compiler/weights`` (a link to
the repository's ``weights/``, copied into the wheel: ``pip install .`` carries the models), found
through :mod:`importlib.resources`; ``$SPDNNC_WEIGHTS`` names another folder.
"""

from __future__ import annotations

import difflib
import os
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from pydantic import ValidationError

from ...errors import ModelError
from .records import read_json
from .shiprecord import MAX_RECORD_BYTES, AnyRecord, SegmenterRecord, record_kind

NAME = re.compile(r"^[a-z0-9][a-z0-9\-]{0,39}$")
SEGMENTER = "paper-segmenter"  # what a gray+seg model given no class-id map segments with


def weights_dir() -> Path:
    """Where shipped models are looked up: ``$SPDNNC_WEIGHTS``, else the package's data (the
    repository's ``weights/`` where the link is a plain file, as in a clone without links)."""
    env = os.environ.get("SPDNNC_WEIGHTS")
    if env:
        return Path(env)
    packaged = resources.files("spdnn_compiler") / "weights"
    if isinstance(packaged, Path) and packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parents[3] / "weights"


@dataclass(frozen=True)
class Shipped:
    """One shipped model: its checkpoint and its record (None when it has none, or one that
    is not a model record: the listing shows the model without its figures)."""

    name: str
    checkpoint: Path
    record: AnyRecord | None

    @property
    def summary(self) -> str:
        """One line: input -> target, epochs, test PSNR and delta<1.25 on exact truth (a
        segmenter: input -> classes, epochs, test mIoU and pixel accuracy)."""
        r = self.record
        if r is None:
            return f"{self.name}: ? -> ?, ? epochs; no test record"
        if isinstance(r, SegmenterRecord):
            miou, accuracy = r.model_test.get("miou"), r.model_test.get("pixel_accuracy")
            scores = (
                f"test mIoU {miou:.3f}, pixel accuracy {accuracy:.3f}"
                if miou is not None and accuracy is not None
                else "no test record"
            )
            head = f"{r.input} -> {len(r.classes)} classes"
            return f"{self.name}: {head}, {r.epochs} epochs; {scores}"
        psnr, d1 = r.model_test.get("psnr"), r.model_test.get("a1")
        figures = (
            f"test PSNR {psnr:.2f} dB, d<1.25 {d1:.3f}"
            if psnr is not None and d1 is not None
            else "no test record"
        )
        return f"{self.name}: {r.input} -> {r.target}, {r.epochs} epochs; {figures}"


def _record(path: Path) -> AnyRecord | None:
    """The record at ``path``: a ModelError when it cannot be read or is not JSON, None when it
    is JSON but not a model record."""
    data = read_json(path, "model record", MAX_RECORD_BYTES)
    try:
        return record_kind(data).model_validate(data)
    except ValidationError:
        return None


def shipped_models() -> list[Shipped]:
    """Every shipped model, by name."""
    folder = weights_dir()
    if not folder.is_dir():
        return []
    found = []
    for ckpt in sorted(folder.glob("*.pt")):
        if NAME.match(ckpt.stem):
            record = ckpt.with_suffix(".json")
            found.append(Shipped(ckpt.stem, ckpt, _record(record) if record.is_file() else None))
    return found


def shipped_path(name: str) -> Path | None:
    """The checkpoint of the shipped model ``name``, or None when there is none."""
    if not NAME.match(name) or Path(name).is_file():  # a file of that name is a path; a folder
        return None  # (e.g. the output of predict -o paper-gray) does not hide the model
    path = weights_dir() / f"{name}.pt"
    return path if path.is_file() else None


def unknown_name(arg: str) -> ModelError | None:
    """The error for a MODEL argument that reads as a model's name (no file, no suffix) but
    names no shipped model, with the nearest names; None for anything else."""
    if not NAME.match(arg) or Path(arg).exists() or shipped_path(arg) is not None:
        return None
    names = [m.name for m in shipped_models()]
    close = difflib.get_close_matches(arg, names, n=1, cutoff=0.6)
    guess = f"; did you mean {close[0]}?" if close else ""
    return ModelError(
        f"unknown model '{arg}'{guess} (`spdnnc weights` lists them)",
        hint=f"shipped models are looked up in {weights_dir()} ($SPDNNC_WEIGHTS names another "
        "folder); a checkpoint is a file (RUN/best.pt), a spec a *.yaml",
    )


def checkpoint_path(name: str) -> str:
    """A checkpoint argument as a path: a shipped model's name gives its file (so a name works
    wherever a checkpoint does: --init, inherit --from); anything else is returned as given."""
    named = shipped_path(name)
    return str(named) if named is not None else name
