"""Checkpoints are data: tensors, numbers and strings, loaded with ``weights_only=True``.

A checkpoint holds the weights, the optimizer state, epoch and step, the Python, NumPy and torch
RNG states, the run's config, the merged spec (YAML text) and the sha256 of the model source.
It is written to a temporary file in the destination folder, flushed, fsynced and renamed, so a
crash at any moment leaves either the old file or the new one, never half of one.
"""

from __future__ import annotations

import os
import random
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ...errors import Location, ModelError, OutputError

FORMAT = "spdnnc-checkpoint"
VERSION = 1


def rng_state() -> dict[str, Any]:
    """Python, NumPy and torch RNG states as plain data (tuples, ints, tensors)."""
    kind, keys, pos, has_gauss, cached = np.random.get_state()
    return {
        "python": random.getstate(),
        "numpy": (
            str(kind),
            torch.from_numpy(np.asarray(keys, dtype=np.int64)),
            int(pos),
            int(has_gauss),
            float(cached),
        ),
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
    }


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore what :func:`rng_state` captured."""
    random.setstate(state["python"])
    kind, keys, pos, has_gauss, cached = state["numpy"]
    np.random.set_state((kind, keys.numpy().astype(np.uint32), pos, has_gauss, cached))
    torch.set_rng_state(state["torch"])
    if state["cuda"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def save(path: Path, payload: dict[str, Any]) -> None:
    """Write a checkpoint atomically: temporary file, flush, fsync, rename, fsync the folder."""
    payload = {"format": FORMAT, "version": VERSION, **payload}
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        message = f"cannot write the checkpoint: {exc.strerror}"
        raise OutputError(message, Location(str(path))) from None
    try:
        with os.fdopen(fd, "wb") as handle:
            torch.save(payload, handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
        folder = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(folder)
        finally:
            os.close(folder)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        message = f"cannot write the checkpoint: {exc.strerror}"
        raise OutputError(message, Location(str(path))) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load(path: str | Path) -> dict[str, Any]:
    """Read a checkpoint without executing anything in it; refuse anything else."""
    return load_any(path, FORMAT)


def load_any(path: str | Path, kind: str) -> dict[str, Any]:
    """Read a data file of format ``kind`` (a checkpoint, an init.pt) written by :func:`save`."""
    file = Path(path)
    if not file.is_file():
        raise ModelError(
            "checkpoint not found",
            Location(str(file)),
            hint="checkpoints are RUN/last.pt and RUN/best.pt of 'spdnnc train'",
        )
    try:
        data = torch.load(file, map_location="cpu", weights_only=True)
    except Exception as exc:  # any failure to unpickle untrusted bytes means "not a checkpoint"
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelError(
            f"not a readable checkpoint (truncated, or not written by spdnnc train): {first[:200]}",
            Location(str(file)),
        ) from None
    if not isinstance(data, dict) or data.get("format") != kind:
        what = "an spdnnc checkpoint" if kind == FORMAT else f"a {kind} file"
        raise ModelError(
            f"not {what}",
            Location(str(file)),
            hint="checkpoints are RUN/last.pt and RUN/best.pt of 'spdnnc train'"
            if kind == FORMAT
            else "make it with spdnnc inherit",
        )
    if data.get("version") != VERSION:
        raise ModelError(
            f"checkpoint version {data.get('version')} is not supported "
            f"(this spdnnc reads version {VERSION})",
            Location(str(file)),
        )
    return data
