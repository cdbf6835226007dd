"""The safe reader of the files spdnnc writes with ``torch.save`` (checkpoints, init files).

Nothing in a file is executed: it must be a regular file (a FIFO would block, a device never
end), a zip whose directory declares at most :data:`MAX_ENTRIES` entries inflating to at most
:data:`MAX_UNPACKED` bytes (checked before anything is decompressed), and its pickle is read
with ``weights_only=True``; every refusal is one located :class:`ModelError`.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

import torch

from ...errors import Location, ModelError
from ...fileio import special_kind

MAX_UNPACKED = 2 * 1024**3  # bytes the zip entries may inflate to (a paper model: ~6 MB)
MAX_ENTRIES = 100_000  # zip entries (one per tensor storage: a paper model has a few hundred)
HINT = "checkpoints are RUN/last.pt and RUN/best.pt of 'spdnnc train'"


def regular(path: str | Path) -> bool:
    """Whether ``path`` is a regular file (a stat, nothing opened)."""
    try:
        return stat.S_ISREG(os.stat(path).st_mode)
    except (OSError, ValueError):
        return False


@contextlib.contextmanager
def opened(path: str | Path) -> Iterator[BinaryIO]:
    """The file, opened once for reading: a missing one, a link loop, a folder, a FIFO or a
    device is refused as what it is (from a stat, before anything opens it: a FIFO would
    block; and the open never blocks either)."""
    file = Path(path)
    _check_regular(file)
    try:
        fd = os.open(file, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise ModelError(
            f"cannot read the checkpoint: {exc.strerror or exc}", Location(str(file))
        ) from None
    with os.fdopen(fd, "rb") as handle:
        if not stat.S_ISREG(os.fstat(handle.fileno()).st_mode):  # replaced since the stat
            raise ModelError("not a checkpoint: it is not a regular file", Location(str(file)))
        yield handle


def is_zip(handle: BinaryIO) -> bool:
    """Whether an open file is a torch zip (by content, not by extension); rewound after."""
    try:
        head = handle.read(4)
        return head == b"PK\x03\x04" and zipfile.is_zipfile(handle)
    except OSError:
        return False
    finally:
        handle.seek(0)


def read_payload(path: str | Path, kind: str, what: str, hint: str) -> dict[str, Any]:
    """Unpickle a data file of format ``kind`` (a checkpoint, an init.pt) written by
    :func:`.checkpoint.save` (opened once; :func:`payload`)."""
    with opened(path) as handle:
        return payload(handle, Path(path), kind, what, hint)


def payload(handle: BinaryIO, file: Path, kind: str, what: str, hint: str) -> dict[str, Any]:
    """The data of an open file of format ``kind``; ``what`` and ``hint`` name it when its
    format is another.

    The zip's directory is read first: entries that would inflate past :data:`MAX_UNPACKED`
    are refused before anything is decompressed.
    """
    total = _check_zip(handle, file)
    try:
        handle.seek(0)
        data = torch.load(handle, map_location="cpu", weights_only=True)
    except Exception as exc:  # any failure to unpickle untrusted bytes means "not a checkpoint"
        if isinstance(exc, MemoryError) or "can't allocate memory" in str(exc):
            raise ModelError(
                f"the checkpoint inflates to {total / 1024**3:.1f} GB, more memory than this "
                "process can allocate",
                Location(str(file)),
                hint="free memory (or raise the process's memory limit), or use another file",
            ) from None
        raise ModelError(
            "not a readable checkpoint (truncated, or not written by spdnnc train): "
            + _unpickle_failure(exc),
            Location(str(file)),
            hint="use a checkpoint written by spdnnc train; never load a file you do not trust",
        ) from None
    if not isinstance(data, dict) or data.get("format") != kind:
        raise ModelError(f"not {what}", Location(str(file)), hint=hint)
    return data


def _check_regular(file: Path) -> None:
    """A checkpoint is a regular file: a missing one, a link loop, a folder, a FIFO or a device
    is named as what it is."""
    try:
        mode = os.stat(file).st_mode
    except FileNotFoundError:
        message = "checkpoint not found" + (" (a dangling symlink)" if file.is_symlink() else "")
        raise ModelError(message, Location(str(file)), hint=HINT) from None
    except OSError as exc:
        why = "a symlink loop" if exc.errno == errno.ELOOP else (exc.strerror or str(exc))
        raise ModelError(f"cannot read the checkpoint: {why}", Location(str(file))) from None
    if not stat.S_ISREG(mode):
        raise ModelError(
            f"not a checkpoint: it is {special_kind(mode)}", Location(str(file)), hint=HINT
        )


def _unpickle_failure(exc: Exception) -> str:
    """Why torch's weights-only unpickler refused a file, in a few words (torch's own message
    ends with advice to load with ``weights_only=False``, which spdnnc never does)."""
    text = str(exc).strip()
    if not text:
        return type(exc).__name__
    if "weights_only" not in text and "WeightsUnpickler" not in text:
        return text.splitlines()[0][:200]
    if "global" in text.lower():  # a class or function to call: what a hostile pickle holds
        return "it holds objects other than tensors and plain data, which spdnnc never loads"
    detail = (
        text.split("WeightsUnpickler error:", 1)[-1] if "WeightsUnpickler error:" in text else ""
    )
    lines = [line.strip() for line in detail.splitlines() if line.strip()]
    return f"its pickle is damaged ({lines[0][:80]})" if lines else "its pickle is damaged"


def _entry_count(handle: BinaryIO) -> int:
    """The entries a zip's end record declares (zip64 too), read before zipfile builds one
    object per entry; 0 when there is no readable end record (zipfile then says why)."""
    try:
        handle.seek(max(0, handle.seek(0, os.SEEK_END) - 22 - 0xFFFF))  # + a comment
        tail = handle.read()
        end = tail.rfind(b"PK\x05\x06")
        if end < 0 or len(tail) < end + 22:
            return 0
        count = int.from_bytes(tail[end + 10 : end + 12], "little")
        if count != 0xFFFF or end < 20 or tail[end - 20 : end - 16] != b"PK\x06\x07":
            return count
        handle.seek(int.from_bytes(tail[end - 12 : end - 4], "little"))  # the zip64 record
        record = handle.read(56)
        if record[:4] != b"PK\x06\x06" or len(record) < 40:
            return count
        return int.from_bytes(record[32:40], "little")
    except OSError:
        return 0


def _check_zip(handle: BinaryIO, file: Path) -> int:
    """Refuse a file that is not a zip, has more entries than any checkpoint, or whose entries
    inflate past the cap; returns the bytes its entries inflate to (as its directory says)."""
    entries = _entry_count(handle)
    if entries > MAX_ENTRIES:
        raise ModelError(
            f"the checkpoint's zip holds {entries:,} entries (at most {MAX_ENTRIES:,} are read)",
            Location(str(file)),
            hint="a damaged or hostile file; use another checkpoint",
        )
    try:
        handle.seek(0)
        with zipfile.ZipFile(handle) as archive:
            total = sum(info.file_size for info in archive.infolist())
    except (zipfile.BadZipFile, OSError, ValueError):
        raise ModelError(
            "not a readable checkpoint (not a zip archive as torch.save writes)",
            Location(str(file)),
            hint=HINT,
        ) from None
    if total > MAX_UNPACKED:
        raise ModelError(
            f"the checkpoint would inflate to {total / 1024**3:.1f} GB (at most "
            f"{MAX_UNPACKED / 1024**3:.0f} GB are read)",
            Location(str(file)),
            hint="a damaged or hostile file; use another checkpoint",
        )
    return total


def is_checkpoint(path: str | Path) -> bool:
    """True when the file looks like a torch zip checkpoint (by content, not by extension);
    never blocks on a FIFO, never reads a device: only a regular file is looked into."""
    if not regular(path):
        return False
    try:
        with opened(path) as handle:
            return is_zip(handle)
    except ModelError:
        return False
