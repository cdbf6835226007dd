"""Bounded file discovery: folder walks and glob patterns that end on symlink loops.

``os.walk(followlinks=True)`` and ``glob.glob('**', recursive=True)`` follow a symlink to a
folder above it for ever (two such loops make the number of paths grow exponentially). These
walkers follow links to folders but enter each real folder (device, inode) once, and stop with
a DataError after ``MAX_ENTRIES`` directory entries or ``MAX_SECONDS`` of walking.
"""

from __future__ import annotations

import fnmatch
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

from ...errors import DataError, Location

MAX_ENTRIES = 2_000_000  # directory entries looked at by one walk or pattern
MAX_SECONDS = 60.0
_MAGIC = re.compile(r"[*?[]")


@dataclass
class Budget:
    """What one listing may still look at: entries and time; DataError naming ``what`` past it."""

    what: str
    entries: int = field(default_factory=lambda: MAX_ENTRIES)  # read when made (tests patch)
    seconds: float = field(default_factory=lambda: MAX_SECONDS)
    start: float = field(default_factory=time.monotonic)
    count: int = 0

    def spend(self) -> None:
        """Count one directory entry; DataError once over the entry or time cap."""
        self.count += 1
        if self.count > self.entries:
            raise DataError(
                f"more than {self.entries:,} files and folders looked at (a symlink loop, or "
                "too large a tree?)",
                Location(self.what),
                hint="name a smaller folder or a narrower pattern",
            )
        if not self.count % 1024 and time.monotonic() - self.start > self.seconds:
            raise DataError(
                f"listing the files took more than {self.seconds:g} s ({self.count:,} entries)",
                Location(self.what),
                hint="name a smaller folder or a narrower pattern",
            )


def _first_visit(folder: Path, seen: set[tuple[int, int]]) -> bool:
    """True the first time the real folder (device, inode) behind ``folder`` is entered."""
    try:
        info = os.stat(folder)
    except OSError:
        return False
    key = (info.st_dev, info.st_ino)
    if key in seen:
        return False
    seen.add(key)
    return True


def _entries(folder: Path, budget: Budget) -> list[os.DirEntry[str]]:
    """The sorted entries of a folder (none if unreadable), each counted against the budget."""
    entries = []
    try:
        with os.scandir(folder) as it:
            for entry in it:
                budget.spend()
                entries.append(entry)
    except OSError:
        return []
    return sorted(entries, key=lambda e: e.name)


def _is_dir(entry: os.DirEntry[str]) -> bool:
    """True for a folder or a link to one."""
    try:
        return entry.is_dir()
    except OSError:
        return False


def walk_files(root: Path, recursive: bool = True, budget: Budget | None = None) -> list[Path]:
    """The files below ``root`` (links to files and folders followed, each real folder entered
    once), sorted per folder; only ``root``'s own entries if not ``recursive``."""
    budget = budget or Budget(str(root))
    found: list[Path] = []
    seen: set[tuple[int, int]] = set()
    stack = [Path(root)]
    while stack:
        folder = stack.pop()
        if not _first_visit(folder, seen):
            continue
        subs = []
        for entry in _entries(folder, budget):
            if not _is_dir(entry):
                found.append(folder / entry.name)
            elif recursive:
                subs.append(folder / entry.name)
        stack.extend(reversed(subs))
    return sorted(found)


def walk_dirs(root: Path, budget: Budget, hidden: bool = True) -> list[Path]:
    """``root`` and every folder below it, each real folder once, links followed (sorted);
    ``hidden=False`` skips folders whose name starts with a dot, as glob's ``**`` does."""
    found: list[Path] = []
    seen: set[tuple[int, int]] = set()
    stack = [Path(root)]
    while stack:
        folder = stack.pop()
        if not _first_visit(folder, seen):
            continue
        found.append(folder)
        for entry in _entries(folder, budget):
            if _is_dir(entry) and (hidden or not entry.name.startswith(".")):
                stack.append(folder / entry.name)
    return sorted(found)


def glob_paths(pattern: str, recursive: bool = False) -> list[str]:
    """``glob.glob(pattern, recursive=recursive)``, sorted, hidden names skipped, with ``**``
    (when ``recursive``) entering each real folder once; one :class:`Budget` for it all."""
    parts = [p for p in pattern.split("/") if p]
    fixed = []
    while parts and not _MAGIC.search(parts[0]):
        fixed.append(parts.pop(0))
    base = ("/" if pattern.startswith("/") else "") + "/".join(fixed)
    budget = Budget(pattern)
    found = _match(Path(base or "."), parts, recursive, budget)
    return sorted({str(p) for p in found})


def _match(folder: Path, parts: list[str], recursive: bool, budget: Budget) -> list[Path]:
    """The existing paths below ``folder`` that match the pattern components ``parts``."""
    if not parts:
        return [folder] if os.path.lexists(folder) else []
    head, rest = parts[0], parts[1:]
    if head == "**" and recursive:
        found = []
        for sub in walk_dirs(folder, budget, hidden=False):
            if rest:
                found += _match(sub, rest, recursive, budget)
            else:  # a trailing ** matches every file and folder below, as glob's
                found += [sub] if sub != folder else []
                found += [
                    sub / e.name for e in _entries(sub, budget) if _visible(e) and not _is_dir(e)
                ]
        return found
    if not _MAGIC.search(head):
        return _match(folder / head, rest, recursive, budget)
    found = []
    for entry in _entries(folder, budget):
        if _visible(entry) or head.startswith("."):
            if fnmatch.fnmatchcase(entry.name, head) and (not rest or _is_dir(entry)):
                found += _match(folder / entry.name, rest, recursive, budget)
    return found


def _visible(entry: os.DirEntry[str]) -> bool:
    """False for a hidden name (glob skips them unless the pattern starts with a dot)."""
    return not entry.name.startswith(".")
