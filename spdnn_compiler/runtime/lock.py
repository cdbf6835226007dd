"""One writer per folder: an advisory lock on a run folder, a study folder or predict's output.

:func:`folder_lock` takes ``fcntl.flock`` on ``FOLDER/.spdnnc.lock`` (created), writes the
holder's PID and command line into it, and releases it on exit (the file is removed). The lock
belongs to the open file, so a writer that dies, even by ``kill -9``, releases it with its
process: a lock file left behind is never "stale" (the next writer locks it again). A second
writer is refused at once (:class:`.errors.OutputError`, exit 2) with the first's PID and command.

Removing the file on exit races with a writer that opened it just before: that writer's lock
would be on a file no longer in the folder, so after locking the inode is compared with the
path's, and the lock is taken again on the new file when they differ.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from pydantic import BaseModel, ConfigDict, ValidationError

from ..errors import Location, OutputError, clip
from ..fileio import not_a_folder

LOCK_NAME = ".spdnnc.lock"
MAX_HOLDER_BYTES = 4096
ATTEMPTS = 16  # re-locks after the file was replaced under us (each a lost race; never many)


class Holder(BaseModel):
    """The lock file's record: the holding process's PID and command line."""

    model_config = ConfigDict(frozen=True)

    pid: int
    command: str

    def text(self) -> str:
        """The lock file's content: one JSON line."""
        return json.dumps(self.model_dump()) + "\n"


def _command() -> str:
    """This process's command line, short (for the holder's record)."""
    argv = [Path(sys.argv[0]).name, *sys.argv[1:]] if sys.argv else ["?"]
    return " ".join(argv)[:300]


def holder(folder: Path) -> tuple[int | None, str]:
    """The PID and command recorded in ``folder``'s lock file (None, "" when unreadable)."""
    try:
        fd = os.open(folder / LOCK_NAME, os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW)
    except OSError:
        return None, ""
    try:
        raw = os.read(fd, MAX_HOLDER_BYTES)
    except OSError:
        raw = b""
    finally:
        os.close(fd)
    try:
        record = Holder.model_validate_json(raw)
    except ValidationError:
        return None, ""
    return record.pid, record.command


def _open(path: Path) -> int:
    try:
        return os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
    except OSError as exc:
        why = "it is a link" if exc.errno == errno.ELOOP else exc.strerror or str(exc)
        raise OutputError(f"cannot lock the folder: {why}", Location(str(path))) from None


def _refusal(folder: Path, what: str) -> OutputError:
    pid, command = holder(folder)
    who = f"PID {pid}: {clip(command, 200)}" if pid is not None else "another process"
    return OutputError(
        f"another spdnnc is writing this {what} ({who})",
        Location(str(folder)),
        hint="wait for it to finish (or stop it), or choose another folder",
    )


def _acquire(folder: Path, what: str) -> int:
    """An open, locked descriptor of ``folder``'s lock file, with this process's record."""
    path = folder / LOCK_NAME
    for _ in range(ATTEMPTS):
        fd = _open(path)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise _refusal(folder, what) from None
            raise OutputError(
                f"cannot lock the folder: {exc.strerror}", Location(str(path))
            ) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(path, follow_symlinks=False).st_ino
        except OSError:
            same = False
        if same:
            record = Holder(pid=os.getpid(), command=_command()).text()
            os.ftruncate(fd, 0)
            os.pwrite(fd, record.encode("utf-8"), 0)
            return fd
        os.close(fd)  # the file was removed (or replaced) after we opened it: lock the new one
    raise OutputError("cannot lock the folder: its lock file keeps changing", Location(str(path)))


def _missing(root: Path) -> list[Path]:
    """``root`` and its ancestors that do not exist yet (deepest first): what mkdir creates."""
    missing: list[Path] = []
    path = root
    while not path.exists() and not path.is_symlink() and path != path.parent:
        missing.append(path)
        path = path.parent
    return missing


@contextmanager
def folder_lock(folder: str | Path, what: str = "folder") -> Iterator[Path]:
    """Hold ``folder``'s lock (creating the folder) for the ``with`` block; ``what`` names it in
    the refusal ("run folder", "study folder"). The folders it created (``--out a/b/run``: also
    ``a`` and ``a/b`` when they were missing) that are still empty on exit are removed again,
    never one that existed."""
    root = Path(folder)
    created = _missing(root)
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        why = not_a_folder(root, exc)
        raise OutputError(f"cannot create the {what}: {why}", Location(str(root))) from None
    fd = _acquire(root, what)
    try:
        yield root
    finally:
        try:
            (root / LOCK_NAME).unlink(missing_ok=True)  # while still locked: see the module doc
        except OSError:
            pass
        os.close(fd)  # releases the lock
        for made in created:  # deepest first; stops at the first that is not empty
            try:
                made.rmdir()  # only when empty
            except OSError:
                break
