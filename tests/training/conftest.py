"""Fixtures for the training runtime: a small synth data set with targets, and a tiny spec."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import traceback
from collections.abc import Sequence
from pathlib import Path

import pytest

# 12 samples split 70/20/10 -> 8 train, 2 val, 2 test; small renders keep the suite fast.
COUNT, SIZE, SEED = 12, "64x212", 3

# Two convs, a dense bottleneck with dropout (so resuming must restore the RNG) and the default
# sigmoid output; 1x32x96 input (the data is resized to it).
TINY_SPEC = """\
name: tiny
input: {channels: 1, height: 32, width: 96}
defaults: {filters: 4}
layers:
  - 3C
  - 3C4P
  - 8F
  - 192F
  - 3C4P
"""


def spdnnc(*args: str, check: bool = True, **kw: object) -> subprocess.CompletedProcess[str]:
    """Run the installed CLI (``python -m spdnn_compiler``) and return its result."""
    cmd = [sys.executable, "-m", "spdnn_compiler", *args]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=600, **kw)  # type: ignore[call-overload]
    if check and result.returncode != 0:
        raise AssertionError(f"{' '.join(args)} failed ({result.returncode}):\n{result.stderr}")
    return result


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    """``spdnnc ARGS`` in this process (click's runner): for calls that end early, e.g. a
    refusal, where a new interpreter's start-up (torch alone ~2.5 s) is most of the cost. The
    environment and torch's thread count are restored afterwards; an exception other than an
    exit is a traceback on stderr with status 1, as the installed command would print it."""
    import torch
    from click.testing import CliRunner

    from spdnn_compiler.cli import main

    environ, threads = dict(os.environ), torch.get_num_threads()
    try:
        result = CliRunner().invoke(main, list(args), prog_name="spdnnc")
    finally:  # what a command may set for its process: the environment, torch's threads
        for key in set(os.environ) - set(environ):
            del os.environ[key]
        os.environ.update(environ)
        torch.set_num_threads(threads)
    stderr = result.stderr
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        info = result.exc_info or (None, result.exception, None)
        stderr += "".join(traceback.format_exception(info[1]))
    return subprocess.CompletedProcess(list(args), result.exit_code, result.stdout, stderr)


def kill_once_written(args: Sequence[str], path: Path, timeout: float = 120) -> None:
    """Start ``spdnnc ARGS`` (``python -m spdnn_compiler``), kill -9 it as soon as ``path``
    exists (a run's first checkpoint) and reap it; fails if it ended before it could be killed."""
    cmd = [sys.executable, "-m", "spdnn_compiler", *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + timeout
    while not path.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()


# A one-conv segmenter: one linear logit per class (11) on the tiny spec's input.
SEG_SPEC = """\
name: tinyseg
input: {channels: 1, height: 32, width: 96}
defaults: {filters: 4}
layers:
  - 3C
output: {label: 3C, filters: 11, activation: linear, batch_norm: false}
"""


def make_data(root: Path, count: int, size: str, seed: int, jobs: int = 1) -> Path:
    """A synth folder with its stereo targets, made through the CLI as a user would."""
    spdnnc("data", "synth", "--out", str(root), "--count", str(count), "--size", size,
           "--seed", str(seed), "--jobs", str(jobs))  # fmt: skip
    spdnnc("data", "targets", str(root), "--jobs", str(jobs))
    return root


@pytest.fixture(scope="session")
def train_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 12-sample synth folder with stereo targets; tests must not modify it."""
    return make_data(tmp_path_factory.mktemp("train") / "synth", COUNT, SIZE, SEED)


@pytest.fixture(scope="session")
def tiny_spec(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny spec as a file."""
    path = tmp_path_factory.mktemp("spec") / "tiny.yaml"
    path.write_text(TINY_SPEC, encoding="utf-8")
    return path


@pytest.fixture(scope="session")
def tiny_run(tiny_spec: Path, train_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished 1-epoch run of the tiny spec; tests must not modify it."""
    out = tmp_path_factory.mktemp("tiny_run") / "run"
    spdnnc(
        "train",
        str(tiny_spec),
        "--data",
        str(train_data),
        "--out",
        str(out),
        "--epochs",
        "1",
        "--batch-size",
        "4",
        "--workers",
        "0",
    )
    return out


@pytest.fixture(scope="session")
def tiny_segmenter(tmp_path_factory: pytest.TempPathFactory, train_data: Path) -> Path:
    """SEG_SPEC trained 1 epoch on the session's data (in this process): its best.pt; tests
    must not modify it."""
    root = tmp_path_factory.mktemp("tinyseg")
    spec = root / "tinyseg.yaml"
    spec.write_text(SEG_SPEC, encoding="utf-8")
    args = ["--task", "segmentation", "--epochs", "1", "--batch-size", "4", "--workers", "0"]
    run = cli("train", str(spec), "--data", str(train_data), "--out", str(root / "run"), *args)
    assert run.returncode == 0, run.stderr
    return root / "run" / "best.pt"
