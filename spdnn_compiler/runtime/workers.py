"""The runtime's one worker pool: map a function over items, serially or in processes, with a bar.

:func:`imap_progress` yields ``fn(item)`` in the order of ``items``. With ``jobs > 1`` it runs
``fn`` in forked worker processes, submitting only a few chunks ahead, so a million items never
become a million pending futures. The workers cannot outlive the process that started them:
each asks the kernel for SIGKILL when its parent dies (Linux ``PR_SET_PDEATHSIG``), and a
watchdog thread in each worker exits when its parent process changes (the fallback where
``prctl`` does not exist, and for a parent that died before the worker set it up). Workers
ignore Ctrl-C: the parent receives it, cancels what has not started and waits for the rest.

The pool must be iterated from the thread that created the generator: the kernel ties
``PR_SET_PDEATHSIG`` to the thread that forked the worker. A worker's exception (a ``DataError``
keeps its location, since ``SpdnnError`` pickles) is raised in the parent when its result is due.

It imports no numpy or torch (multiprocessing and tqdm: ~30 ms).
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from itertools import islice
from typing import TypeVar

from .progress import Progress

T = TypeVar("T")
R = TypeVar("R")

JOBS_PER_CPU = 2  # the cap: more workers than this per CPU only cost memory
AHEAD = 2  # chunks submitted per worker before the first result is taken
WATCHDOG_SECONDS = 0.5  # how often a worker checks that its parent still lives
_PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>


def default_jobs() -> int:
    """Worker processes by default: the CPUs this process may use (at least 1)."""
    if hasattr(os, "sched_getaffinity"):
        return max(len(os.sched_getaffinity(0)), 1)
    return max(os.cpu_count() or 1, 1)  # pragma: no cover - macOS, Windows


def max_jobs() -> int:
    """The most worker processes :func:`check_jobs` allows: ``JOBS_PER_CPU`` per usable CPU."""
    return JOBS_PER_CPU * default_jobs()


def check_jobs(jobs: int | None, note: Callable[[str], None] | None = None) -> int:
    """The worker count to use for a requested ``jobs`` (None: every CPU), from 1 to the cap.

    Asking for more than :func:`max_jobs` gives the cap, and ``note`` (if given) receives a
    sentence saying so: thousands of workers would only exhaust the memory.
    """
    if jobs is None:
        return default_jobs()
    if jobs > max_jobs():
        if note is not None:
            note(
                f"--jobs {jobs} is more than {JOBS_PER_CPU} workers per CPU; using {max_jobs()} "
                f"({default_jobs()} CPUs)"
            )
        return max_jobs()
    return max(jobs, 1)


def imap_progress(
    fn: Callable[[T], R],
    items: Iterable[T],
    jobs: int = 1,
    desc: str | None = None,
    total: int | None = None,
    chunksize: int = 1,
    unit: str = "sample",
) -> Iterator[R]:
    """``fn(item)`` for each item, in order; in ``jobs`` processes when ``jobs > 1``.

    ``fn`` must be a module-level function (it is pickled by name) and ``items`` picklable.
    ``desc`` shows progress on stderr (:class:`.progress.Progress`: a bar on a terminal, a plain
    line every 30 s otherwise) of ``total`` steps. ``jobs`` is capped by :func:`check_jobs` and
    by the number of chunks.
    """
    jobs = check_jobs(jobs)
    if total is not None:
        jobs = min(jobs, max(-(-total // max(chunksize, 1)), 1))
    bar = Progress(total, desc, unit=unit) if desc is not None else None
    try:
        results = _serial(fn, items) if jobs <= 1 else _pooled(fn, items, jobs, chunksize)
        for result in results:
            yield result
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()


def _serial(fn: Callable[[T], R], items: Iterable[T]) -> Iterator[R]:
    """The one-process path: no pool, no pickling."""
    for item in items:
        yield fn(item)


def _pooled(fn: Callable[[T], R], items: Iterable[T], jobs: int, chunksize: int) -> Iterator[R]:
    """Chunks of ``items`` in a process pool, at most ``AHEAD * jobs`` chunks in flight."""
    context = multiprocessing.get_context("fork") if sys.platform.startswith("linux") else None
    pool = ProcessPoolExecutor(
        max_workers=jobs, mp_context=context, initializer=_init_worker, initargs=(os.getpid(),)
    )
    iterator = iter(items)
    chunks = iter(lambda: list(islice(iterator, max(chunksize, 1))), [])
    pending: deque[Future[list[R]]] = deque()
    try:
        for chunk in islice(chunks, AHEAD * jobs):
            pending.append(pool.submit(_run_chunk, fn, chunk))
        while pending:
            done = pending.popleft().result()
            for chunk in islice(chunks, 1):
                pending.append(pool.submit(_run_chunk, fn, chunk))
            yield from done
    finally:
        for future in pending:
            future.cancel()
        pool.shutdown(wait=True, cancel_futures=True)


def _run_chunk(fn: Callable[[T], R], chunk: list[T]) -> list[R]:
    """Worker side: one chunk, in order."""
    return [fn(item) for item in chunk]


def _init_worker(parent: int) -> None:
    """Worker set-up: ignore Ctrl-C, die with the parent (prctl, plus a watchdog thread)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent)


def die_with_parent(parent: int) -> None:
    """End this process when ``parent`` dies: prctl's SIGKILL, plus a watchdog thread.

    Used by the pool's workers and by every torchrun rank (whose parent is the agent).
    """
    _die_with_parent()
    if os.getppid() != parent:  # the parent died before the line above took effect
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


def _die_with_parent() -> None:
    """Ask Linux to SIGKILL this process when its parent dies; no-op elsewhere."""
    if not sys.platform.startswith("linux"):
        return  # pragma: no cover - the watchdog thread covers other systems
    try:
        libc = ctypes.CDLL(None, use_errno=True)  # the loaded C library; no ldconfig lookup
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - no libc prctl: the watchdog remains
        pass


def _watch_parent(parent: int) -> None:
    """Exit this worker as soon as ``parent`` is no longer its parent process."""
    while os.getppid() == parent:
        time.sleep(WATCHDOG_SECONDS)
    os._exit(1)
