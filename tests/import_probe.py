"""Import each named module in a process of its own that has loaded no module of the package.

Run as ``python tests/import_probe.py MODULE...``; prints one JSON object per module:
``{"module", "ok", "error"}``. The parent first imports torch, numpy and pydantic (torch alone
costs seconds; every runtime module loads them), then forks one child per module, so each child
starts from the package unloaded, as a fresh interpreter would, without paying them again; any
other library loads in the child, as it would fresh. A child reports through a pipe (a module
that prints cannot garble the report), and one that dies or hangs is reported as failed.
"""

from __future__ import annotations

import importlib
import json
import os
import select
import signal
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

PRELOAD = ("torch", "numpy", "pydantic")
TIMEOUT_S = 120.0  # one module's import
JOBS = 2  # children at a time


def _child(module: str, out: int) -> None:
    quiet = os.open(os.devnull, os.O_WRONLY)
    os.dup2(quiet, 1)  # what the module prints, buffered or not, is not the parent's report
    try:
        importlib.import_module(module)
        result = {"module": module, "ok": True, "error": ""}
    except BaseException as exc:  # noqa: BLE001 - any failure is the finding
        result = {"module": module, "ok": False, "error": f"{type(exc).__name__}: {exc}"}
    os.write(out, json.dumps(result).encode())
    os._exit(0)


@dataclass
class Child:
    """One forked import: its module, process, pipe, what it wrote and its deadline."""

    module: str
    pid: int
    fd: int
    deadline: float
    chunks: list[bytes] = field(default_factory=list)

    def result(self) -> dict[str, object]:
        """Reap the child; its report, or why there is none."""
        os.close(self.fd)
        if time.monotonic() >= self.deadline:
            os.kill(self.pid, signal.SIGKILL)
        _, status = os.waitpid(self.pid, 0)
        if self.chunks:
            return dict(json.loads(b"".join(self.chunks)))
        why = f"the child ended with status {status} and no report"
        return {"module": self.module, "ok": False, "error": why}


def start(module: str) -> Child:
    """Fork a child that imports ``module`` and writes its report to a pipe."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(read)
        _child(module, write)
    os.close(write)
    return Child(module, pid, read, time.monotonic() + TIMEOUT_S)


def probe_all(modules: list[str], jobs: int = JOBS) -> Iterator[dict[str, object]]:
    """Every module's report, ``jobs`` children at a time (one process: no threads to fork)."""
    waiting, running = list(reversed(modules)), {}
    while waiting or running:
        while waiting and len(running) < jobs:
            child = start(waiting.pop())
            running[child.fd] = child
        wait = max(0.0, min(c.deadline for c in running.values()) - time.monotonic())
        ready, _, _ = select.select(list(running), [], [], wait)
        for fd in ready or [fd for fd, c in running.items() if time.monotonic() >= c.deadline]:
            chunk = os.read(fd, 65536) if fd in ready else b""
            if chunk:
                running[fd].chunks.append(chunk)
            else:
                yield running.pop(fd).result()


def main(modules: list[str]) -> None:
    for name in PRELOAD:
        try:
            importlib.import_module(name)
        except ImportError:  # not installed: the child imports what it can
            pass
    assert not [m for m in sys.modules if m.split(".")[0] == "spdnn_compiler"]
    for result in probe_all(modules):
        os.write(1, (json.dumps(result) + "\n").encode())  # one write: a line stays whole


if __name__ == "__main__":
    main(sys.argv[1:])
