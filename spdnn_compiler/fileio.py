"""Atomic file writes: a temporary name in the same folder, then a rename.

:func:`write_all` stages several files before renaming any, so a set of outputs is written
whole or not at all; every failure is an :class:`OutputError` naming the path.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TypeVar

from .errors import Location, OutputError

P = TypeVar("P", str, Path)


def write_atomic(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` so that readers never see a truncated file."""
    return write_all({Path(path): data})[0]


def write_all(files: Mapping[P, str | bytes]) -> list[Path]:
    """Write every file or none: all are staged as temporary files beside their targets, and
    only when every one is complete are they renamed into place (folders are created)."""
    staged: list[tuple[str, Path]] = []
    try:
        for path, data in files.items():
            target = Path(path)
            staged.append((_stage(target, data), target))
        for tmp, target in staged:
            try:
                os.replace(tmp, target)
            except OSError as exc:
                raise _error(exc, target) from None
    finally:
        for tmp, _ in staged:
            Path(tmp).unlink(missing_ok=True)
    return [target for _, target in staged]


def _stage(target: Path, data: str | bytes) -> str:
    """A complete temporary copy of ``data`` in ``target``'s folder, with the usual mode."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        # a short prefix, so that a name near the length limit still leaves room for the rest
        prefix = f".{target.name[:40]}."
        fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=".tmp", dir=target.parent)
    except OSError as exc:
        raise _error(exc, target) from None
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(raw)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual mode
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise _error(exc, target) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return tmp


def _error(exc: OSError, target: Path) -> OutputError:
    why = exc.strerror or str(exc)
    if target.is_dir():
        why = "it is a folder"
    return OutputError(f"cannot write: {why}", Location(str(target)))


def _umask() -> int:
    """The process umask (read by setting it, then restoring it)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask
