"""What a data folder holds, as one hash, and the record a training run keeps of it.

:func:`data_fingerprint` is the sha256 of the folder's split and of every sample file's name
(relative, so the folder may move), size and modification time. A run folder records it when
its training starts (``RUN/data.json``, :func:`record_data`); a resume compares the data it is
given with that record (:func:`check_data`) by content, not by the path's spelling: another
folder reached by the same relative path from another directory, or the same folder changed
while the run was interrupted, is refused.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from pydantic import BaseModel, ConfigDict, StrictStr, ValidationError

from ...errors import DataError, Location, SpdnnError, clip
from ...fileio import parse_json, read_bounded, resolved, write_atomic
from .sources import DataSource, open_source

RECORD = "data.json"
MAX_RECORD_BYTES = 1 << 16


def data_fingerprint(data: str | Path | DataSource) -> str:
    """sha256 of the data folder's split and of every sample file's size and mtime. ``data``:
    a folder, or its source already opened (not opened again; the same value)."""
    source = open_source(data)
    digest = hashlib.sha256(json.dumps(source.split, sort_keys=True).encode())
    for name in sorted(source.samples):
        paths = [source.samples[name].left, source.samples[name].right]
        paths += [source.map_path(name, key) for key in source.maps]
        for path in paths:
            shown = os.path.relpath(path, source.root)  # the folder may move
            try:
                st = Path(path).stat()
                digest.update(f"{shown}:{st.st_size}:{st.st_mtime_ns};".encode())
            except OSError:
                digest.update(f"{shown}:-;".encode())
    return digest.hexdigest()


class DataRecord(BaseModel):
    """``RUN/data.json``: the fingerprint of the data a run started on, and the folder's
    resolved path then (for the message; "?" when not recorded)."""

    model_config = ConfigDict(frozen=True)

    fingerprint: StrictStr
    path: str = "?"

    def text(self) -> str:
        """The file's text: one JSON line."""
        return json.dumps(self.model_dump()) + "\n"


def _record(run: Path) -> DataRecord | None:
    """``run``'s record, or None when it has none that reads as one (no check then)."""
    path = run / RECORD
    if not path.is_file():
        return None
    try:
        body = parse_json(read_bounded(path, MAX_RECORD_BYTES, RECORD), RECORD, str(path))
        return DataRecord.model_validate(body)
    except (SpdnnError, ValidationError):
        return None


def recorded(run: Path) -> str | None:
    """The fingerprint ``run`` recorded when its training started (None: no readable record,
    e.g. a run of an older version)."""
    record = _record(run)
    return None if record is None else record.fingerprint


def record_data(run: Path, data: str | Path, fingerprint: str | None = None) -> str:
    """Write ``RUN/data.json`` for a run that starts on ``data`` (its fingerprint and its
    resolved path, for the message); returns the fingerprint."""
    value = fingerprint or data_fingerprint(data)
    write_atomic(run / RECORD, DataRecord(fingerprint=value, path=str(resolved(data))).text())
    return value


def check_data(run: Path, data: str | Path) -> None:
    """DataError when ``data`` is not what ``run`` started on, by content (a copy of the same
    files, or the folder moved, is the same data; no record: no check)."""
    record = _record(run)
    if record is None or record.fingerprint == data_fingerprint(data):
        return
    then, now = record.path, str(resolved(data))
    which = "this folder changed since" if then == now else f"it started on {clip(then, 200)}"
    raise DataError(
        f"the data folder is not the one this run started on ({which}; its files differ)",
        Location(str(data)),
        hint=f"resume with the data the run started on, or start a new --out (the record: "
        f"{run / RECORD})",
    )
