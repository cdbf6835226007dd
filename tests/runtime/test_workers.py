"""The one worker pool: ordered results, errors, the --jobs cap, and no orphans after kill -9."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from spdnn_compiler.errors import DataError, Location
from spdnn_compiler.runtime import workers


def _square(x: int) -> int:
    return x * x


def _fail_on_3(x: int) -> int:
    if x == 3:
        raise DataError("bad sample", Location("x/3.png"))
    return x


def _pid(_: int) -> int:
    time.sleep(0.05)
    return os.getpid()


def _death_signal(_: int) -> int:
    """PR_GET_PDEATHSIG of the calling process."""
    import ctypes

    value = ctypes.c_int()
    ctypes.CDLL(None).prctl(2, ctypes.byref(value), 0, 0, 0)  # PR_GET_PDEATHSIG
    return value.value


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl is Linux only")
def test_workers_ask_for_sigkill_when_the_parent_dies() -> None:
    assert set(workers.imap_progress(_death_signal, range(4), jobs=2)) == {signal.SIGKILL}


@pytest.mark.parametrize("jobs", [1, 2])
def test_results_come_in_order(jobs: int) -> None:
    items = range(23)
    results = list(workers.imap_progress(_square, items, jobs, chunksize=4))
    assert results == [x * x for x in items]


def test_pool_runs_in_other_processes() -> None:
    pids = set(workers.imap_progress(_pid, range(8), jobs=2, total=8))
    assert os.getpid() not in pids and 1 <= len(pids) <= 2


def test_worker_error_arrives_with_its_location() -> None:
    with pytest.raises(DataError, match="bad sample") as info:
        list(workers.imap_progress(_fail_on_3, range(10), jobs=2))
    assert info.value.location is not None and info.value.location.file == "x/3.png"


def test_items_are_consumed_lazily() -> None:
    """An endless iterable works: only a few chunks are submitted ahead of the results."""
    taken = []

    def endless() -> Iterator[int]:
        n = 0
        while True:
            taken.append(n)
            yield n
            n += 1

    results = workers.imap_progress(_square, endless(), jobs=2, chunksize=3)
    assert [next(results) for _ in range(5)] == [0, 1, 4, 9, 16]
    results.close()  # type: ignore[attr-defined]
    assert len(taken) <= (workers.AHEAD * 2 + 2) * 3


def test_check_jobs_caps_with_a_note() -> None:
    notes: list[str] = []
    cpus = len(os.sched_getaffinity(0))  # what this process may run on, independently read
    assert workers.check_jobs(None) == cpus
    assert workers.check_jobs(1, notes.append) == 1 and notes == []
    assert workers.check_jobs(10**6, notes.append) == 2 * cpus  # two per CPU at most
    assert notes and "--jobs 1000000" in notes[0] and str(workers.max_jobs()) in notes[0]


def _children(pid: int) -> set[int]:
    """Live (non-zombie) processes whose parent is ``pid``, read from /proc."""
    found = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            fields = stat.rsplit(")", 1)[1].split()  # after "pid (comm)": state, ppid, ...
            if int(fields[1]) == pid and fields[0] != "Z":
                found.add(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    """True if ``pid`` exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_die_with_a_killed_parent(tmp_path: Path) -> None:
    """kill -9 the parent of ``data synth --jobs 2``: no worker survives a few seconds later."""
    code = "from spdnn_compiler.cli import main; main()"
    args = ["data", "synth", "--out", str(tmp_path / "ds"), "--count", "400"]
    proc = subprocess.Popen(
        [sys.executable, "-c", code, *args, "--size", "64x212", "--jobs", "2"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group, so a failing test can clean up
    )
    try:
        deadline = time.monotonic() + 60
        workers: set[int] = set()
        while time.monotonic() < deadline and len(workers) < 2 and proc.poll() is None:
            workers = _children(proc.pid)
            time.sleep(0.05)
        assert len(workers) == 2, "the workers never started"
        time.sleep(0.5)  # let them get busy
        proc.kill()
        proc.wait()
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(pid) for pid in workers):
            time.sleep(0.1)
        assert not [pid for pid in workers if _alive(pid)], "workers outlived their parent"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
