"""Bounded reads and atomic writes, for every command.

:func:`read_bounded` is the one reader of a file named from outside: only a regular file
(a FIFO is opened without blocking and refused, like a folder or a device), at most ``limit``
bytes. :func:`write_atomic` writes to a temporary name in the same folder, then renames;
:func:`write_all` stages several files before renaming any, so a set of outputs is written
whole or not at all; every failure is an :class:`OutputError` naming the path.

Where an output may go (:func:`output_target`, checked by every writer, before anything is
touched): a path that does not exist yet, or an existing regular file, is replaced. An existing
path that is not a regular file (a folder, a FIFO, a socket, a character or block device) is
refused. A symlink is written *through*: the file it points to is replaced (the link itself is
kept), under the same rules for the target; a dangling link creates its target, and a link
loop is refused.
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import stat
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TypeVar

from .errors import DataError, Location, OutputError, SpdnnError, clip

P = TypeVar("P", str, Path)
MAX_JSON_DEPTH = 64  # far above any file the project writes, far below Python's recursion limit
MAX_JSON_DIGITS = 30  # an integer literal's digits (2**64 has 20); more is refused, not parsed


def special_kind(mode: int) -> str:
    """What a file that is not a regular file is, in words."""
    kinds = (
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
    )
    return next((word for test, word in kinds if test(mode)), "not a regular file")


def not_a_folder(path: Path, exc: OSError) -> str:
    """Why ``path`` cannot be made a folder: what is there already (a file, a device, a link
    loop), or the system's reason."""
    try:
        mode = os.stat(path).st_mode
    except OSError as again:
        return "a symlink loop" if again.errno == errno.ELOOP else (exc.strerror or str(exc))
    if stat.S_ISDIR(mode):
        return exc.strerror or str(exc)
    return "it is a file" if stat.S_ISREG(mode) else f"it is {special_kind(mode)}"


def read_bounded(
    path: str | Path, limit: int, what: str, error: type[SpdnnError] = DataError
) -> bytes:
    """The bytes of ``what`` at ``path``: a regular file of at most ``limit`` bytes.

    Never blocks on a FIFO, never reads a device without end; symlinks are followed (a loop
    is "cannot read"). Every refusal is an ``error`` naming the path.
    """
    file = str(path)
    try:
        fd = os.open(file, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise error(f"cannot read {what}: {exc.strerror}", Location(file)) from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        raise error(f"cannot read {what}: it is {special_kind(mode)}", Location(file))
    with os.fdopen(fd, "rb") as handle:
        try:
            data = handle.read(limit + 1)
        except OSError as exc:
            raise error(f"cannot read {what}: {exc.strerror}", Location(file)) from None
    if len(data) > limit:
        raise error(
            f"{what} is larger than {limit:,} bytes",
            Location(file),
            hint="check that this is the file you meant",
        )
    return data


def file_sha256(path: str | Path) -> str:
    """sha256 of a file's bytes, read in blocks (an OSError is the caller's)."""
    with open(path, "rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


def output_target(path: str | Path) -> Path:
    """Where an output named ``path`` is written: ``path`` itself, or a symlink's final target.

    Raises :class:`OutputError` (nothing touched) when the path, or the file a link points to,
    exists and is not a regular file, or when the link cannot be resolved (a loop).
    """
    target = Path(path)
    try:
        if target.is_symlink():
            target = Path(os.path.realpath(target, strict=False))
            os.stat(target)  # a loop is ELOOP here; a dangling link is ENOENT (fine)
    except FileNotFoundError:
        return target
    except OSError as exc:
        why = exc.strerror or str(exc)
        raise OutputError(f"cannot write: {why}", Location(str(path))) from None
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        return target
    except OSError as exc:
        raise _error(exc, target) from None
    if not stat.S_ISREG(mode):
        shown = str(path) if str(path) == str(target) else f"{path} -> {target}"
        raise OutputError(
            f"cannot write: it is {special_kind(mode)}",
            Location(shown),
            hint="name a regular file (or a new path) for the output",
        )
    return target


def output_folder(path: str | Path, what: str = "folder") -> Path:
    """A folder that outputs go into: created when missing; :class:`OutputError` (nothing
    touched) when the path, links followed, is something else (a file, a FIFO, a device), a
    link loop, or a folder this process cannot write."""
    target = Path(path)
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        try:
            target.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise _error(exc, target) from None
        return target
    except OSError as exc:
        raise OutputError(f"cannot write: {exc.strerror or exc}", Location(str(path))) from None
    if not stat.S_ISDIR(mode):
        kind = "a file" if stat.S_ISREG(mode) else special_kind(mode)
        hint = "move it away, or choose another output"
        raise OutputError(
            f"cannot write the {what} here: it is {kind}", Location(str(path)), hint=hint
        )
    if not os.access(target, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write into the {what}: permission denied", Location(str(path)))
    return target


def resolved(path: str | Path) -> Path:
    """``path`` absolute with every link followed (as far as they resolve; never raises)."""
    return Path(os.path.realpath(os.path.abspath(path)))


def refuse_aliases(output: str | Path, inputs: Sequence[str | Path], what: str = "output") -> None:
    """Raise :class:`OutputError` when ``output`` (links followed) is one of ``inputs``, or lies
    inside one of them that is a folder: a command never writes over, or into, what it reads."""
    target = resolved(output)
    for given in inputs:
        source = resolved(given)
        if target == source or (source.is_dir() and target.is_relative_to(source)):
            inside = "is" if target == source else "lies inside"
            raise OutputError(
                f"the {what} {inside} one of the command's inputs ({clip(str(given), 200)})",
                Location(str(output)),
                hint="write the outputs somewhere else",
            )


def json_depth(text: str) -> int:
    """The deepest nesting of ``[``/``{`` in a JSON text (brackets inside strings not counted)."""
    depth = deepest = 0
    in_string = escaped = False
    for char in text:
        if in_string:
            if escaped:
                escaped = False
            elif char == "\\":
                escaped = True
            elif char == '"':
                in_string = False
        elif char == '"':
            in_string = True
        elif char in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif char in "]}":
            depth -= 1
    return deepest


def parse_json(
    text: str | bytes,
    what: str,
    file: str,
    error: type[SpdnnError] = DataError,
    max_depth: int = MAX_JSON_DEPTH,
) -> object:
    """Parse ``what`` (the text of ``file``): nesting deeper than ``max_depth`` is refused before
    parsing (no RecursionError), as are invalid UTF-8 and JSON, an integer of more than
    :data:`MAX_JSON_DIGITS` digits, a float too large for a double (it would read as inf) and
    ``NaN``/``Infinity`` (not JSON, though Python writes them); every refusal an ``error``."""
    try:
        body = text.decode("utf-8") if isinstance(text, bytes) else text
    except UnicodeDecodeError as exc:
        raise error(f"malformed {what} (not UTF-8: {exc.reason})", Location(file)) from None
    depth = json_depth(body)
    if depth > max_depth:
        raise error(
            f"malformed {what}: it nests {depth:,} levels deep, more than the {max_depth} allowed",
            Location(file),
        )

    def refuse(literal: str, why: str) -> SpdnnError:
        shown = literal if len(literal) <= 40 else f"{literal[:20]}...{literal[-10:]}"
        return error(
            f"malformed {what}: the number {shown} {why}",
            Location(file),
            hint="numbers must be finite and of ordinary size",
        )

    def integer(literal: str) -> int:
        if len(literal.lstrip("-")) > MAX_JSON_DIGITS:
            raise refuse(literal, f"has more than {MAX_JSON_DIGITS} digits")
        return int(literal)

    def real(literal: str) -> float:
        value = float(literal)
        if not math.isfinite(value):
            raise refuse(literal, "is too large for a double")
        return value

    def constant(literal: str) -> float:
        raise refuse(literal, "is not JSON (only finite numbers are)")

    try:
        return json.loads(body, parse_int=integer, parse_float=real, parse_constant=constant)
    except (ValueError, RecursionError) as exc:
        raise error(f"malformed {what} ({str(exc)[:200]})", Location(file)) from None


def write_atomic(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` so that readers never see a truncated file."""
    return write_all({Path(path): data})[0]


def write_all(files: Mapping[P, str | bytes]) -> list[Path]:
    """Write every file or none: all are staged as temporary files beside their targets, and
    only when every one is complete are they renamed into place (folders are created).

    Every path is checked by :func:`output_target` before anything is written."""
    names = [Path(path) for path in files]
    targets = [(output_target(path), data) for path, data in files.items()]  # all checked first
    staged: list[tuple[str, Path]] = []
    try:
        for target, data in targets:
            staged.append((_stage(target, data), target))
        for tmp, target in staged:
            try:
                os.replace(tmp, target)
            except OSError as exc:
                raise _error(exc, target) from None
    finally:
        for tmp, _ in staged:
            Path(tmp).unlink(missing_ok=True)
    return names  # as asked (a symlink's target is what was replaced)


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
