"""spdnnc experiment run --cluster: the study's trainings as tasks on Dask distributed.

A tiny study (one seed, 10 trainings: a scratch run, a warm run, the ablation's parts, warm
start, widened network and compute-matched parts) is run sequentially and on a local cluster of
2 worker processes, the cluster run first interrupted (Ctrl-C once its tasks are submitted)
and then run again; both ``results.json`` are equal but for the wall-clock fields. The plan's
folders are the sequential runner's; the worker's checks, the address rules and an unreachable
scheduler are tested without a cluster.
"""

from __future__ import annotations

import json
import multiprocessing
import socket
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import torch
from click.testing import CliRunner
from conftest import make_data

from spdnn_compiler.cli import main
from spdnn_compiler.errors import DataError, ToolError
from spdnn_compiler.runtime.data.classes import NUM_CLASSES
from spdnn_compiler.runtime.data.fingerprint import data_fingerprint
from spdnn_compiler.runtime.study import cluster, cluster_session
from spdnn_compiler.runtime.study.results import StudyResults
from spdnn_compiler.runtime.study.resultsfile import read_results
from spdnn_compiler.runtime.study.runner import run_study, sized
from spdnn_compiler.runtime.study.runs import Job, StudyOptions
from spdnn_compiler.runtime.study.segmenter import write_labels
from spdnn_compiler.runtime.study.studyfile import read_study

SPEC = """\
name: {name}
input: {{channels: 1, height: 32, width: 96}}
defaults: {{filters: 4}}
layers: [3C, 3C{pool}P, 3C]
"""
STUDY = """\
name: tiny
specs: [a.yaml, b.yaml]
train: {epochs: 1, batch_size: 4}
seeds: [0]
runs:
  - {name: exp2, input: gray, target: post}
  - {name: warm2, input: gray, target: post, kind: warm}
ablation: {run: exp2, wide: c.yaml, compute_matched: {max_epochs: 2}}
examples: 1
"""
# What differs between two studies that computed the same: what a wall clock measures (the
# training times and rates, the speed and step timings, the study's own time) and a warm start's
# stamp.init, the sha256 of its parts' checkpoint files, which hold their training times and
# folder. Everything else (metrics per image, losses per epoch, the other stamps) must agree.
WALL_CLOCK = frozenset({"seconds", "train_seconds", "samples_per_s", "parts_seconds",
                        "merged_seconds", "scratch_seconds", "speed", "step_time"})  # fmt: skip
PER_FOLDER = ("stamp", "init")  # (parent key, key)


def _study(folder: Path, text: str = STUDY) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "a.yaml").write_text(SPEC.format(name="alpha", pool=2))
    (folder / "b.yaml").write_text(SPEC.format(name="beta", pool=4))
    (folder / "c.yaml").write_text(SPEC.format(name="gamma", pool=2).replace("s: 4", "s: 6"))
    (folder / "study.yaml").write_text(text)
    return folder / "study.yaml"


@pytest.fixture(scope="module")
def study_files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The study file and 16 small scenes with targets (11 train, 3 val, 2 test)."""
    base = tmp_path_factory.mktemp("cluster")
    return _study(base / "spec"), make_data(base / "data", 16, "48x160", 11, jobs=2)


def _run(study: Path, data: Path, out: Path, echo: Callable[[str], None], **opts: Any
         ) -> StudyResults:  # fmt: skip
    before = torch.get_num_threads()
    torch.set_num_threads(1)  # as the workers (--threads 1)
    try:
        return run_study(str(study), str(data), str(out),
                         StudyOptions(ablation=True, threads=1, **opts), echo)  # fmt: skip
    finally:
        torch.set_num_threads(before)


@pytest.fixture(scope="module")
def sequential(study_files: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory
               ) -> Path:  # fmt: skip
    study, data = study_files
    out = tmp_path_factory.mktemp("sequential") / "out"
    _run(study, data, out, print)
    return out


def _differences(a: Any, b: Any, path: str = "") -> list[str]:
    """Where two records differ, as paths, leaving out WALL_CLOCK and PER_FOLDER."""
    if isinstance(a, dict) and isinstance(b, dict):
        keys = [k for k in sorted(set(a) | set(b))
                if k not in WALL_CLOCK and (path.rpartition(".")[2], k) != PER_FOLDER]  # fmt: skip
        return [d for k in keys for d in _differences(a.get(k), b.get(k), f"{path}.{k}")]
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True))
                for d in _differences(x, y, f"{path}[{i}]")]  # fmt: skip
    return [] if a == b else [f"{path}: {str(a)[:80]} != {str(b)[:80]}"]


def _finished(root: Path) -> set[str]:
    return {p.parent.relative_to(root).as_posix() for p in root.rglob("eval.json")}


def test_the_plan_is_the_sequential_runners_trainings(study_files: tuple[Path, Path],
                                                      sequential: Path) -> None:  # fmt: skip
    """Every run folder the sequential study trained is one task's, and no task is extra;
    the warm starts wait for their parts, the compute-matched parts for the merged run."""
    study_path, data = study_files
    study, base, names, wide = read_study(study_path)
    study, opts = sized(study, StudyOptions(ablation=True))
    assert study.ablation is not None and wide == "gamma" and study.ablation.wide is not None
    job = Job(study, opts, str(data), sequential, data_fingerprint(str(data)), print)
    specs = dict(zip(names, (str(base / s) for s in study.specs), strict=True))
    tasks = cluster.plan(job, specs, (0,), (wide, str(base / study.ablation.wide)))
    folders = [f for t in tasks for f in t.folders]
    assert len(folders) == len(set(folders)) == 10
    assert set(folders) == _finished(sequential)
    for i, task in enumerate(tasks):
        assert all(j < i for j in task.after)  # in an order that runs sequentially too
        waits = {f for j in task.after for f in tasks[j].folders}
        if task.kind == "warm":
            assert waits == {f"{task.parts}/{name}/seed0" for name in names}
        elif task.kind == "compute":
            assert waits == {"runs/exp2/seed0"}
        else:
            assert not waits


@pytest.fixture(scope="module")
def distributed() -> Any:
    return pytest.importorskip("distributed", reason="the cluster extra (distributed) is not "
                               "installed: pip install -e '.[cluster]'")  # fmt: skip


class _Interrupt:
    """The client's echo, raising KeyboardInterrupt (Ctrl-C) once the tasks are submitted."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def __call__(self, line: str) -> None:
        self.lines.append(line)
        if line.startswith("cluster local:2: "):
            raise KeyboardInterrupt


def test_a_local_cluster_study_equals_the_sequential_one(
    distributed: Any, study_files: tuple[Path, Path], sequential: Path, tmp_path: Path
) -> None:
    """Ctrl-C right after the 10 tasks were handed to 2 worker processes cancels them (at most
    the two a worker had started may finish); the same command trains the rest there, reuses
    what finished, and gives the sequential study's results but for the wall clocks."""
    study, data = study_files
    out = tmp_path / "out"
    interrupt = _Interrupt()
    with pytest.raises(KeyboardInterrupt):
        _run(study, data, out, interrupt, cluster="local:2")
    assert interrupt.lines == ["cluster local:2: 10 training tasks, 2 workers"]
    early = _finished(out)
    assert len(early) <= 2  # the pending tasks were cancelled
    assert not (out / cluster.TOKEN).exists() and not (out / "results.json").exists()
    stamps = {f: (out / f / "eval.json").stat().st_mtime_ns for f in early}
    lines: list[str] = []
    _run(study, data, out, lines.append, cluster="local:2")
    assert {f: (out / f / "eval.json").stat().st_mtime_ns for f in early} == stamps
    assert sum(line.startswith("cluster: ") for line in lines) == 10
    trained = [line for line in lines if ": training (" in line or ": resuming (" in line]
    assert trained == []  # after the cluster, the client only reused finished folders
    assert sum(line.endswith(": finished, unchanged, reused") for line in lines) == 10
    got = json.loads((out / "results.json").read_text())
    want = json.loads((sequential / "results.json").read_text())
    assert _differences(got, want) == []
    read_results(out)  # and the file is a valid study record


def test_a_worker_refuses_another_data_folder_or_study_folder(study_files: tuple[Path, Path],
                                                               tmp_path: Path) -> None:  # fmt: skip
    """check_worker: the token the client wrote must be in the study folder the worker sees,
    and the data folder's fingerprint there must be the client's."""
    study_path, data = study_files
    study, _, _, _ = read_study(study_path)
    (tmp_path / cluster.TOKEN).write_text("abc\n")
    job = Job(study, StudyOptions(), str(data), tmp_path, data_fingerprint(str(data)), print)
    from spdnn_compiler import __version__

    cluster.check_worker(job, cluster.Check("abc", __version__))  # the same: no error
    with pytest.raises(DataError, match="does not see the client's study folder") as exc:
        cluster.check_worker(job, cluster.Check("other", __version__))
    assert "at the client's paths" in (exc.value.hint or "")
    moved = Job(study, StudyOptions(), str(data), tmp_path, "0" * 64, print)
    with pytest.raises(DataError, match="is not the client's .its fingerprint differs") as exc:
        cluster.check_worker(moved, cluster.Check("abc", __version__))
    assert exc.value.location is not None and exc.value.location.file == str(data)
    with pytest.raises(ToolError, match="runs spdnnc"):
        cluster.check_worker(job, cluster.Check("abc", "0.0.0-other"))


def test_a_worker_checks_the_predicted_labels_it_sees(
    study_files: tuple[Path, Path], tmp_path: Path
) -> None:
    """seg: predicted: the worker recomputes the overlay's fingerprint (the data's and the
    labels' digest) from what it sees and compares it with the client's, as the segmenter
    wrote it; a worker seeing other labels is refused (before, every worker refused every
    overlay: the make paper study on local:2 stopped)."""
    study_path, data = study_files
    study, _, _, _ = read_study(study_path)
    (tmp_path / cluster.TOKEN).write_text("abc\n")
    job = Job(study, StudyOptions(), str(data), tmp_path, data_fingerprint(str(data)), print)
    labels, _ = write_labels(job, _Zeros(), (32, 96), "key")  # the client's, as the study does
    job = replace(job, labels=labels)
    from spdnn_compiler import __version__

    cluster.check_worker(job, cluster.Check("abc", __version__))  # the client's labels: no error
    semantic = Path(labels.data) / "semantic"
    first = sorted(semantic.iterdir())[0]
    first.write_bytes(first.read_bytes() + b"\0")  # another segmenter's labels, say
    with pytest.raises(DataError, match="is not the client's .its fingerprint differs") as exc:
        cluster.check_worker(job, cluster.Check("abc", __version__))
    assert exc.value.location is not None and exc.value.location.file == labels.data


class _Zeros(torch.nn.Module):
    """A 'segmenter' that predicts class 0 everywhere."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.zeros(x.shape[0], NUM_CLASSES, *x.shape[2:])


def _check_in(queue: Any, job: Job, check: cluster.Check) -> None:
    try:
        cluster.check_worker(job, check)
        queue.put("")
    except ToolError as exc:
        queue.put(exc.format())


def test_a_daemonic_worker_is_refused(study_files: tuple[Path, Path], tmp_path: Path) -> None:
    """A task in a daemonic process (dask worker's default) could not start the processes of
    a run (its data cache's pool), so the worker refuses it, saying how to start workers."""
    from spdnn_compiler import __version__

    study_path, data = study_files
    (tmp_path / cluster.TOKEN).write_text("abc\n")
    job = Job(read_study(study_path)[0], StudyOptions(), str(data), tmp_path,
              data_fingerprint(str(data)), print)  # fmt: skip
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    check = cluster.Check("abc", __version__)
    process = context.Process(target=_check_in, args=(queue, job, check), daemon=True)
    process.start()
    message = queue.get(timeout=60)
    process.join(60)
    assert message.startswith("worker ") and "runs tasks in a daemonic process" in message
    assert "hint: start the workers with DASK_DISTRIBUTED__WORKER__DAEMON=False" in message


@pytest.mark.parametrize(
    ("option", "in_file", "address"),
    [
        (None, None, None),
        (None, "tcp://h:8786", "tcp://h:8786"),
        ("local:2", "tcp://h:8786", "local:2"),  # the command line wins
        ("none", "tcp://h:8786", None),  # --cluster none: trained here
    ],
)
def test_the_command_line_wins(option: str | None, in_file: str | None,
                               address: str | None) -> None:  # fmt: skip
    assert cluster_session.cluster_address(option, in_file) == address


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _cli(study: Path, tmp_path: Path, *extra: str) -> Any:
    return CliRunner().invoke(main, ["experiment", "run", str(study), "--data",
                                     str(tmp_path / "data"), "--out", str(tmp_path / "o"),
                                     *extra])  # fmt: skip


def test_an_unreachable_scheduler_is_a_clear_error_in_bounded_time(
    distributed: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """No scheduler listens: exit 2 after the connect timeout with the reason and how to start
    one, from --cluster and from the study file's cluster: alike."""
    monkeypatch.setattr(cluster_session, "CONNECT_TIMEOUT_S", 2.0)
    address = f"tcp://127.0.0.1:{_free_port()}"
    in_file = _study(tmp_path / "b", STUDY + f"cluster: {address}\n")
    for study, extra in ((_study(tmp_path / "a"), ("--cluster", address)), (in_file, ())):
        start = time.perf_counter()
        result = _cli(study, tmp_path, *extra)
        assert time.perf_counter() - start < 15  # 2 s to connect, and the CLI's own work
        assert result.exit_code == 2, result.output
        assert f"error: cannot reach a Dask scheduler at {address}" in result.output
        assert "Timed out trying to connect" in result.output
        assert "hint: start a scheduler with `dask scheduler`" in result.output
        assert "Traceback" not in result.output and not (tmp_path / "o" / "runs").exists()


def test_a_bad_address_is_refused(tmp_path: Path) -> None:
    study = _study(tmp_path, STUDY + "cluster: 'tcp://a b'\n")
    result = _cli(study, tmp_path)
    assert result.exit_code == 2 and "study.yaml:10: cluster: String should match" in (
        result.output
    ), result.output
    result = _cli(_study(tmp_path / "c"), tmp_path, "--cluster", "local:0")
    assert result.exit_code == 2 and "expected local:N with N from 1 to 256" in result.output
    start = time.perf_counter()  # no port: refused at once, not after Dask's 40 s close
    result = _cli(_study(tmp_path / "d"), tmp_path, "--cluster", "bogus")
    assert result.exit_code == 2 and "'bogus' is not a scheduler address" in result.output
    assert time.perf_counter() - start < 15 and "Traceback" not in result.output


@pytest.fixture
def without_distributed(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed: ImportError
    yield


def test_without_distributed_the_hint_says_what_to_install(without_distributed: None,
                                                           tmp_path: Path) -> None:  # fmt: skip
    result = _cli(_study(tmp_path), tmp_path, "--cluster", "local:2")
    assert result.exit_code == 2
    assert "error: --cluster needs Dask distributed, which is not installed" in result.output
    assert "pip install -e '.[cluster]'" in result.output


def test_a_workers_lines_name_their_run(capsys: pytest.CaptureFixture[str]) -> None:
    """Two workers' lines interleave in one log: each names the run it trains, once."""
    cluster._worker_echo("epoch 6/30  train 0.03320", run="runs/exp1/seed0")
    cluster._worker_echo("results/x/runs/exp1/seed0: resuming", run="runs/exp1/seed0")
    host = f"[{socket.gethostname()}:"
    first, second = capsys.readouterr().out.splitlines()
    assert first.startswith(host) and first.endswith("] runs/exp1/seed0: epoch 6/30  train 0.03320")
    assert second.endswith("] results/x/runs/exp1/seed0: resuming")
