"""``spdnnc experiment run --cluster ADDRESS``: a study's trainings as tasks on a Dask cluster.

The study's training runs are independent but for a few orderings (a warm start after its
parts, a compute-matched part after the merged run whose FLOPs it is given). :func:`plan` lists
them as :class:`RunTask` objects, each naming the tasks it waits for; :func:`train_on_cluster` hands
them to Dask distributed (futures with those dependencies), waits, and returns. The runner then
goes through the study as it always does: every run folder is finished and unchanged, so it is
reused, and ``results.json`` is assembled by the same code from the same ``eval.json`` files as
the sequential study's. Whatever the plan did not train (the segmenter, the examples, the
baselines, the voting, the step timing) is done on the client, as before.

Each task runs :func:`.runs.train_and_eval` on a worker, in the study folder at its own path:
the data folder and the study folder are shared (the same path on every worker). Before a task
starts, the worker checks that it sees the client's study folder (a token the client wrote
there) and the client's data (:func:`..data.fingerprint.data_fingerprint`), and refuses
otherwise. A run interrupted anywhere resumes, cluster or not, as a sequential study's run
does. Each worker prints its runs' progress, prefixed with its host and process id.
"""

from __future__ import annotations

import multiprocessing
import os
import secrets
import socket
import threading
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from ... import __version__
from ...errors import DataError, Location, ToolError
from ...fileio import write_atomic
from ..data.fingerprint import data_fingerprint
from ..data.layout import SEMANTIC
from ..options import set_threads
from ..train.labels import labels_digest
from .ablation_runs import compute_matched
from .cluster_session import Cluster
from .results import SeedResult
from .runs import (
    Echo,
    Job,
    labels_fingerprint,
    method_of,
    parts_of,
    read_eval,
    train_and_eval,
    warm_seed,
)
from .studyfile import RunSpec

if TYPE_CHECKING:
    from distributed import Client, Future

TOKEN = ".spdnnc-cluster"  # in the study folder while tasks run: the workers' proof they see it
DAEMON_HINT = "start the workers with DASK_DISTRIBUTED__WORKER__DAEMON=False dask worker ..."
SHARE_HINT = (
    "every worker must see the data and study folders at the client's paths (a shared disk; "
    "a copy of the data made with rsync -a keeps the modification times its fingerprint reads)"
)


@dataclass(frozen=True)
class RunTask:
    """One task: one arm's trainings for a group of seeds, each in ``home/seed<k>``.

    ``train``: :func:`.runs.train_and_eval` of ``specs`` merged; ``warm``: the merged model of
    ``specs`` from the parts under ``parts`` (:func:`.runs.warm_seed`); ``compute``: the part
    named ``part`` given the training FLOPs of the merged run of ``specs``
    (:func:`.ablation_runs.compute_matched`). ``after``: the indices of the tasks to finish
    first.
    """

    kind: Literal["train", "warm", "compute"]
    run: RunSpec
    specs: tuple[tuple[str, str], ...]  # (spec name, spec path)
    home: str  # relative to the study root
    seeds: tuple[int, ...]
    parts: str | None = None
    part: str | None = None
    after: tuple[int, ...] = ()

    @property
    def folders(self) -> list[str]:
        return [f"{self.home}/seed{seed}" for seed in self.seeds]


@dataclass(frozen=True)
class Check:
    """What a worker compares with its own view before a task starts."""

    token: str
    version: str


class _Plan:
    def __init__(self) -> None:
        self.tasks: list[RunTask] = []

    def add(self, task: RunTask) -> int:
        self.tasks.append(task)
        return len(self.tasks) - 1

    def warm(
        self, run: RunSpec, specs: tuple[tuple[str, str], ...], home: str, parts: str, seed: int
    ) -> int:
        """Each spec alone, then the merged model warm-started from them."""
        after = tuple(
            self.add(RunTask("train", run, (s,), f"{parts}/{s[0]}", (seed,))) for s in specs
        )
        return self.add(RunTask("warm", run, specs, home, (seed,), parts=parts, after=after))


def plan(
    job: Job, specs: dict[str, str], seeds: tuple[int, ...], wide: tuple[str, str] | None = None
) -> list[RunTask]:
    """Every training of the study (runs, and with --ablation the ablation's), one task per arm
    and seed, in the folders :func:`.runner.study_runs` and :func:`.ablation_runs.run_ablation`
    give them."""
    out, pairs = _Plan(), tuple(specs.items())
    merged: dict[tuple[str, int], int] = {}
    for run in job.study.runs:
        home = f"runs/{run.name}"
        for seed in seeds:
            merged[run.name, seed] = (
                out.warm(run, pairs, home, f"{home}/parts", seed)
                if run.kind == "warm"
                else out.add(RunTask("train", run, pairs, home, (seed,)))
            )
    ablation = job.study.ablation
    if not job.opts.ablation or ablation is None:
        return out.tasks
    run = next(r for r in job.study.runs if r.name == ablation.run)
    for seed in seeds:
        out.warm(run, pairs, "ablation/warm", "ablation/parts", seed)
        if wide is not None and (ablation.wide_seeds is None or seed in ablation.wide_seeds):
            out.add(RunTask("train", run, (wide,), f"ablation/wide/{wide[0]}", (seed,)))
    matched = ablation.compute_matched
    if matched is None or matched.parts == "best":  # best: chosen once every part has trained,
        return out.tasks  # so the runner trains it on the client afterwards
    for seed in matched.seeds if matched.seeds is not None else seeds:
        if (run.name, seed) not in merged:  # as compute_matched: only the seeds the run has
            continue
        for name in specs:
            out.add(
                RunTask(
                    "compute",
                    run,
                    pairs,
                    f"ablation/compute/{name}",
                    (seed,),
                    part=name,
                    after=(merged[run.name, seed],),
                )
            )
    return out.tasks


def run_task(job: Job, task: RunTask, check: Check, *_after: object) -> list[str]:
    """A task on a worker (one at a time per worker process: torch's threads are global)."""
    with _ONE_AT_A_TIME:
        check_worker(job, check)
        set_threads(job.opts.threads)
        for seed in task.seeds:  # each line names its run: the workers' lines interleave
            named = partial(_worker_echo, run=f"{task.home}/seed{seed}")
            _train_seed(replace(job, echo=named), task, seed)
    return task.folders


_ONE_AT_A_TIME = threading.Lock()


def _train_seed(job: Job, task: RunTask, seed: int) -> SeedResult:
    specs = dict(task.specs)
    folder = job.root / task.home / f"seed{seed}"
    if task.kind == "warm":
        assert task.parts is not None
        parts = parts_of(job, specs, task.run, job.root / task.parts, seed)
        return warm_seed(job, specs, task.run, parts, job.root / task.home, seed)
    if task.kind == "compute":  # the ablation's own rule, on one part and one seed
        assert task.part is not None
        home = job.root / "runs" / task.run.name / f"seed{seed}" / "eval.json"
        merged = method_of(
            job.study,
            task.run,
            task.run.kind,
            {str(seed): SeedResult.model_validate(read_eval(home))},
            list(specs.values()),
        )
        methods, _ = compute_matched(job, {task.part: specs[task.part]}, merged, task.run, (seed,))
        return methods[task.part].seeds[str(seed)]
    return train_and_eval(job, list(specs.values()), task.run, folder, seed)


def check_worker(job: Job, check: Check) -> None:
    """Refuse a task on a worker that does not see the client's study folder and data."""
    host = socket.gethostname()
    if multiprocessing.current_process().daemon:
        raise ToolError(
            f"worker {host} runs tasks in a daemonic process, which may not start the "
            "processes of a run (its data cache, its DataLoader workers)",
            hint=DAEMON_HINT,
        )
    if __version__ != check.version:
        raise ToolError(
            f"worker {host} runs spdnnc {__version__}, the client {check.version}",
            hint="install the same spdnnc on every worker",
        )
    try:
        token = (job.root / TOKEN).read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError):
        token = None
    if token != check.token:
        raise DataError(
            f"worker {host} does not see the client's study folder",
            Location(str(job.root)),
            hint=SHARE_HINT,
        )
    seen = data_fingerprint(job.data)
    sources = [(job.data, seen, job.fingerprint)]
    if job.labels is not None:  # the overlay's fingerprint is the data's and its labels' digest
        digest = labels_digest(Path(job.labels.data) / SEMANTIC)
        sources.append((job.labels.data, labels_fingerprint(seen, digest), job.labels.fingerprint))
    for data, there, fingerprint in sources:
        if there != fingerprint:
            raise DataError(
                f"the data folder on worker {host} is not the client's (its fingerprint differs)",
                Location(data),
                hint=SHARE_HINT,
            )


def _worker_echo(message: str, run: str = "") -> None:
    """A worker's line: its host and process, the run it trains (unless the line names it)."""
    named = f"{run}: " if run and not message.startswith(run) and run not in message else ""
    print(f"[{socket.gethostname()}:{os.getpid()}] {named}{message}", flush=True)


def train_on_cluster(
    cluster: Cluster,
    job: Job,
    specs: dict[str, str],
    seeds: tuple[int, ...],
    wide: tuple[str, str] | None,
) -> None:
    """Every training of :func:`plan` as tasks on ``cluster``; returns when all have finished
    (the runner then reuses each run folder), raises the first task's error."""
    tasks = plan(job, specs, seeds, wide)
    with _token(job.root) as token:
        workers = len(cluster.client.nthreads())
        job.echo(f"cluster {cluster.address}: {len(tasks)} training tasks, {workers} workers")
        _gather(cluster.client, job, tasks, Check(token, __version__), job.echo)


@contextmanager
def _token(root: Path) -> Iterator[str]:
    token = secrets.token_hex(16)
    write_atomic(root / TOKEN, token + "\n")
    try:
        yield token
    finally:
        with suppress(OSError):
            (root / TOKEN).unlink()


def _gather(client: Client, job: Job, tasks: list[RunTask], check: Check, echo: Echo) -> None:
    """Submit the tasks (each after those it names), report each as it finishes, and raise the
    first error; on any error or Ctrl-C, cancel what has not finished."""
    from distributed import KilledWorker, as_completed  # late: an optional extra ([cluster])

    futures: list[Future] = []
    tag = secrets.token_hex(4)
    for i, task in enumerate(tasks):
        after = [futures[j] for j in task.after]
        futures.append(
            client.submit(
                run_task, job, task, check, *after, pure=False, key=f"spdnnc-{tag}-{i}-{task.home}"
            )
        )
    done = 0
    try:
        for future in as_completed(futures, loop=client.loop):
            try:
                folders = future.result()
            except KilledWorker as exc:
                raise ToolError(
                    f"a worker died while training ({exc})"[:400],
                    hint="see the worker's log; the same command resumes the run",
                ) from None
            done += 1
            echo(f"cluster: {done}/{len(tasks)} done: {', '.join(folders)}")
    except BaseException:
        client.cancel(futures, force=True)
        raise
