"""runtime/progress.py: off a terminal (a log, nohup) long work prints a plain line every
PLAIN_PROGRESS_S seconds, through the trainer's echo or on stderr from the worker pool."""

from __future__ import annotations

import re

import pytest

from spdnn_compiler.runtime import progress, workers
from spdnn_compiler.runtime.progress import Progress


def _square(x: int) -> int:
    return x * x


@pytest.fixture(autouse=True)
def off_a_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    """stderr is a log here, also under ``pytest -s`` in a terminal."""
    monkeypatch.setattr(progress.sys.stderr, "isatty", lambda: False)


@pytest.fixture
def every_step(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(progress, "PLAIN_PROGRESS_S", 0.0)


def test_plain_lines_count_rate_and_time_left(every_step: None) -> None:
    lines: list[str] = []
    bar = Progress(4, "epoch 1/3", echo=lines.append, span=" in the epoch")
    for _ in range(4):
        bar.update(1)
    bar.close()
    assert len(lines) == 4
    first = re.fullmatch(
        r"epoch 1/3: 1/4 samples, ([0-9.]+)/s, ([0-9]+) s left in the epoch", lines[0]
    )
    assert first is not None and float(first.group(1)) > 0
    assert lines[-1].startswith("epoch 1/3: 4/4 samples, ") and lines[-1].endswith(
        " 0 s left in the epoch"
    )


def test_unknown_total_and_a_silent_rank(every_step: None) -> None:
    lines: list[str] = []
    bar = Progress(None, "scans", echo=lines.append, unit="scan")
    bar.update(3)
    assert re.fullmatch(r"scans: 3 scans, [0-9.]+/s", lines[0])
    quiet: list[str] = []
    Progress(5, "x", enabled=False, echo=quiet.append).update(5)
    assert quiet == []


def test_no_line_before_the_interval() -> None:
    lines: list[str] = []
    bar = Progress(10, "x", echo=lines.append)
    bar.update(10)
    assert lines == []  # 30 s have not passed


def test_the_worker_pool_prints_on_stderr(
    every_step: None, capsys: pytest.CaptureFixture[str]
) -> None:
    assert list(workers.imap_progress(_square, range(3), 1, "render", 3)) == [0, 1, 4]
    err = capsys.readouterr().err.splitlines()
    assert [line.split(",")[0] for line in err] == [f"render: {i}/3 samples" for i in (1, 2, 3)]
    assert list(workers.imap_progress(_square, range(3), 1)) == [0, 1, 4]  # no desc: nothing
    assert capsys.readouterr().err == ""
