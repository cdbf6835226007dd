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
import json
import os
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from ...errors import Location, ModelError
from ...fileio import read_bounded

NAME = re.compile(r"^[a-z0-9][a-z0-9\-]{0,39}$")
MAX_RECORD_BYTES = 1024 * 1024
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
    """One shipped model: its checkpoint and its record."""

    name: str
    checkpoint: Path
    record: dict[str, Any]

    @property
    def summary(self) -> str:
        """One line: input -> target, epochs, test PSNR and delta<1.25 on exact truth."""
        r = self.record
        test = _field(_field(r, "test"), "model")  # a malformed record reads as "no test record"
        psnr, d1 = test.get("psnr"), test.get("a1")
        numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (psnr, d1))
        figures = f"test PSNR {psnr:.2f} dB, d<1.25 {d1:.3f}" if numbers else "no test record"
        return (
            f"{self.name}: {r.get('input', '?')} -> {r.get('target', '?')}, "
            f"{r.get('epochs', '?')} epochs; {figures}"
        )


def _field(record: dict[str, Any], key: str) -> dict[str, Any]:
    """``record[key]`` when it is a mapping, else an empty one."""
    value = record.get(key)
    return value if isinstance(value, dict) else {}


def _record(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(read_bounded(path, MAX_RECORD_BYTES, "a model record"))
    except (ValueError, RecursionError):
        raise ModelError("the model record is not valid JSON", Location(str(path))) from None
    return data if isinstance(data, dict) else {}


def shipped_models() -> list[Shipped]:
    """Every shipped model, by name."""
    folder = weights_dir()
    if not folder.is_dir():
        return []
    found = []
    for ckpt in sorted(folder.glob("*.pt")):
        if NAME.match(ckpt.stem):
            record = ckpt.with_suffix(".json")
            found.append(Shipped(ckpt.stem, ckpt, _record(record) if record.is_file() else {}))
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
