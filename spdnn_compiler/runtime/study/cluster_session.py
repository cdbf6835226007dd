"""The Dask cluster a study trains on: ``--cluster ADDRESS``, ``local[:N]`` or ``none``.

:func:`session` connects to the cluster the command line or the study file names (before
anything is trained, so a wrong address fails fast) and holds it for the study; ``local:N``
starts N worker processes on this machine for the block and stops them after it. What runs on
the cluster, and how, is :mod:`.cluster`'s.

Late imports: Dask (``dask``, ``distributed``) when a cluster is connected or started: it is an
optional extra (``pip install '.[cluster]'``), so a study without ``--cluster`` runs without it
and one with it fails with a hint.
"""

from __future__ import annotations

import logging
import re
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ...errors import ToolError

if TYPE_CHECKING:
    from distributed import Client

ADDRESS = r"(?:[a-z][a-z0-9+]*://)?[^\s:/]+:[0-9]{1,5}"  # [scheme://]HOST:PORT
NONE = "none"  # --cluster none: train here, whatever the study file says
LOCAL = "local"  # --cluster local[:N]: N worker processes on this machine (LocalCluster)
CONNECT_TIMEOUT_S = 20.0  # to reach the scheduler, and for its first worker to be there
INSTALL_HINT = "pip install -e '.[cluster]' in the checkout (or pip install 'distributed>=2024.1')"
START_HINT = (
    "start a scheduler with `dask scheduler` (it prints its address, tcp://HOST:8786) and "
    "workers with `DASK_DISTRIBUTED__WORKER__DAEMON=False dask worker tcp://HOST:8786 "
    "--nthreads 1`; or pass --cluster local:N for N worker processes here, or --cluster none "
    "to train without a cluster"
)


def cluster_address(option: str | None, in_file: str | None) -> str | None:
    """The cluster to use: the command line's ``--cluster`` wins over the study file's
    ``cluster:``; ``none`` (or neither) trains here."""
    address = option or in_file
    return None if address is None or address == NONE else address


def _local_workers(address: str) -> int | None:
    """N of ``local:N`` (``local``: 2), or None when the address is not a local one."""
    if address != LOCAL and not address.startswith(f"{LOCAL}:"):
        return None
    count = address.partition(":")[2] or "2"
    if not count.isdigit() or not 1 <= int(count) <= 256:
        raise ToolError(f"--cluster {address[:40]}: expected local:N with N from 1 to 256")
    return int(count)


@dataclass(frozen=True)
class Cluster:
    """A Dask client with at least one worker, and the address it was reached at."""

    client: Client
    address: str


@contextmanager
def session(option: str | None, in_file: str | None) -> Iterator[Cluster | None]:
    """The cluster the study names (:func:`cluster_address`), connected for the block; None
    when it names none. Connected before anything is trained, so a wrong address fails fast."""
    address = cluster_address(option, in_file)
    if address is None:
        yield None
        return
    with connected(address) as client:
        yield Cluster(client, address)


@contextmanager
def connected(address: str, timeout: float | None = None) -> Iterator[Client]:
    """A Dask client of the scheduler at ``address`` (or of a LocalCluster started here for
    ``local:N``) with at least one worker; ToolError within ``timeout`` s (default
    :data:`CONNECT_TIMEOUT_S`) when there is none."""
    timeout = CONNECT_TIMEOUT_S if timeout is None else timeout
    count = _local_workers(address)
    try:
        from distributed import Client
    except ImportError:
        raise ToolError(
            "--cluster needs Dask distributed, which is not installed", hint=INSTALL_HINT
        ) from None
    if count is not None:
        with _local(count) as client:
            yield client
        return
    if not re.fullmatch(ADDRESS, address):  # Dask would fail late and hang in its __del__
        raise ToolError(
            f"--cluster {address[:200]!r} is not a scheduler address",
            hint="give tcp://HOST:PORT (dask scheduler prints it), local:N or none",
        )
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except Exception as exc:  # a refused, unroutable or foreign peer: Dask's errors vary
        raise ToolError(
            f"cannot reach a Dask scheduler at {address[:200]} ({exc})"[:400], hint=START_HINT
        ) from None
    with client:
        try:
            client.wait_for_workers(1, timeout=timeout)
        except TimeoutError:
            raise ToolError(
                f"the Dask scheduler at {address[:200]} has no workers (waited {timeout:g} s)",
                hint=START_HINT,
            ) from None
        yield client


@contextmanager
def _local(count: int) -> Iterator[Client]:
    """``count`` worker processes here, one thread each, non-daemonic (a run's DataLoader
    workers are processes). Closing them after their work may outlast the nanny's grace on a
    loaded machine; its "still alive, killing" warning is then only noise, so it is muted."""
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.worker.daemon": False}), _sigint_ignored():
        cluster = LocalCluster(
            n_workers=count, threads_per_worker=1, processes=True, dashboard_address=None
        )
    nanny = logging.getLogger("distributed.nanny")
    try:
        with Client(cluster, set_as_default=False) as client:
            yield client
    finally:
        level = nanny.level
        nanny.setLevel(logging.ERROR)
        try:
            cluster.close()
        finally:
            nanny.setLevel(level)


@contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while the local workers start: they inherit that, so a Ctrl-C in the
    terminal (sent to the whole process group) reaches only the client, which cancels the tasks
    and stops the workers, instead of each worker printing its KeyboardInterrupt."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
