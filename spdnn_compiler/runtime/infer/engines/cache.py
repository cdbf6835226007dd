"""The disk cache of exported ONNX models, so that ONNX Runtime and OpenVINO skip the export
(seconds) when a process runs a model that an earlier one exported.

Where (:func:`folder`): ``$SPDNNC_CACHE_DIR/onnx`` when ``SPDNNC_CACHE_DIR`` is set, else
``$XDG_CACHE_HOME/spdnnc/onnx`` (``~/.cache/spdnnc/onnx`` without ``XDG_CACHE_HOME``);
``SPDNNC_CACHE_DIR=off`` turns the cache off. Deleting the folder clears it.

An entry is one file ``KEY-SHA.onnx``: KEY the sha256 of what determines the bytes
(:func:`.common.cache_key`), SHA the sha256 of the file's bytes. The folder is treated as
hostile: a file is read only when it is a regular file (never through a symlink) of at most
:data:`MAX_BYTES`, and its bytes are used only when they hash to its SHA; any other file under
an entry's name is deleted, and the fresh export written in its place. Entries are written
atomically (a temporary file, then a rename) and at most :data:`MAX_ENTRIES` of at most
:data:`MAX_BYTES` in all are kept, the least recently used deleted first. A cache that cannot
be read or written (a read-only home, a full disk) is skipped, never an error: the model is
exported as without it.

It imports no torch.
"""

from __future__ import annotations

import hashlib
import os
import re
import stat
import time
from pathlib import Path

from ....errors import SpdnnError
from ....fileio import write_atomic

ENV = "SPDNNC_CACHE_DIR"  # the cache's root folder, or OFF
OFF = "off"  # SPDNNC_CACHE_DIR=off: no cache
SUBFOLDER = "onnx"
MAX_ENTRIES = 16  # models kept (the least recently used goes first)
MAX_BYTES = 256 << 20  # bytes kept in all, and the largest entry read
STALE_TMP_S = 3600.0  # a temporary file this old is a dead writer's, removed on eviction
_ENTRY = re.compile(r"^([0-9a-f]{64})-([0-9a-f]{64})\.onnx$")


def folder() -> Path | None:
    """The cache's folder, or None when ``SPDNNC_CACHE_DIR=off``."""
    root = os.environ.get(ENV)
    if root is not None and root.strip().lower() == OFF:
        return None
    if root:
        return Path(root) / SUBFOLDER
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "spdnnc" / SUBFOLDER


def _entries(where: Path) -> list[os.DirEntry[str]]:
    """The folder's entry files (by name; what they are is checked on reading)."""
    try:
        with os.scandir(where) as found:
            return [entry for entry in found if _ENTRY.match(entry.name)]
    except OSError:
        return []


def _read(path: Path) -> bytes | None:
    """A regular file's bytes (not through a symlink, at most :data:`MAX_BYTES`), else None."""
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        return None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_size > MAX_BYTES:
            return None
        with os.fdopen(fd, "rb", closefd=False) as handle:
            data = handle.read(MAX_BYTES + 1)
    except OSError:
        return None
    finally:
        os.close(fd)
    return data if len(data) <= MAX_BYTES else None


def _remove(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass  # gone already, or not ours to remove: never an error


def lookup(key: str) -> bytes | None:
    """The cached bytes for ``key`` when an entry's bytes hash to its name; entries under the
    key that do not (damaged, replaced, a link, a folder) are deleted."""
    where = folder()
    if where is None:
        return None
    for entry in _entries(where):
        match = _ENTRY.match(entry.name)
        if match is None or match.group(1) != key:
            continue
        path = where / entry.name
        data = _read(path)
        if data is not None and hashlib.sha256(data).hexdigest() == match.group(2):
            try:
                os.utime(path)  # recently used: evicted last
            except OSError:
                pass
            return data
        _remove(path)
    return None


def has(key: str) -> bool:
    """Whether ``key`` has an entry (a regular file by its name; its bytes are checked when it
    is read)."""
    where = folder()
    if where is None:
        return False
    for entry in _entries(where):
        if entry.name.startswith(f"{key}-"):
            try:
                if entry.is_file(follow_symlinks=False):
                    return True
            except OSError:
                continue
    return False


def drop(key: str) -> None:
    """Delete every entry of ``key`` (one whose engine disagreed with torch)."""
    where = folder()
    if where is None:
        return
    for entry in _entries(where):
        if entry.name.startswith(f"{key}-"):
            _remove(where / entry.name)


def store(key: str, data: bytes) -> Path | None:
    """Keep ``data`` under ``key`` (its former entries replaced), then evict down to the caps;
    the entry's path, or None when the cache is off, the data too large or the folder not
    writable."""
    where = folder()
    if where is None or len(data) > MAX_BYTES:
        return None
    drop(key)  # also a planted link under the name: never written through
    path = where / f"{key}-{hashlib.sha256(data).hexdigest()}.onnx"
    try:
        write_atomic(path, data)
    except (SpdnnError, OSError):
        return None
    evict(where, keep=path)
    return path


def evict(where: Path, keep: Path | None = None) -> None:
    """Delete the least recently used entries beyond :data:`MAX_ENTRIES` or :data:`MAX_BYTES`
    (``keep``, the entry just written, stays), and temporary files of dead writers."""
    now = time.time()
    try:
        with os.scandir(where) as found:
            for entry in found:
                old = entry.name.endswith(".tmp") and entry.name.startswith(".")
                if old and now - entry.stat(follow_symlinks=False).st_mtime > STALE_TMP_S:
                    _remove(where / entry.name)
    except OSError:
        pass
    sized: list[tuple[float, int, Path]] = []
    for entry in _entries(where):
        try:
            info = entry.stat(follow_symlinks=False)
        except OSError:
            continue
        sized.append((info.st_mtime, info.st_size, where / entry.name))
    sized.sort(key=lambda item: (item[2] != keep, -item[0]))  # keep first, then newest
    count = total = 0
    for _, size, path in sized:
        count, total = count + 1, total + size
        if count > MAX_ENTRIES or total > MAX_BYTES:
            _remove(path)
