"""The one place that talks to Dask (``distributed``): a local cluster of this machine or
an existing scheduler, the runs submitted to it, their state watched.

Each run is one Dask task on a worker with one thread (``threads_per_worker=1``), so a
worker runs one run at a time and the number of workers is the number of concurrent
runs. Nothing is lost when a worker dies: the scheduler hands the runs it held to
another worker (Dask's resilience, up to ``distributed.scheduler.allowed-failures``
deaths per run, 3 by default), and a task that raises is retried once elsewhere
(``retries``). A run that still fails is reported as failed and is run again by
``--resume``.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from common.errors import RigError
from rig.campaign.results import RunTask
from rig.plan.scenario import TimeMode

LOOPBACK = "127.0.0.1"
# A run that raised (a bug, not a failed verdict: execute() judges what it can) is tried
# once more, on whichever worker is free.
RETRIES = 1
SCHEDULER_CONNECT_TIMEOUT_S = 30.0
CLOSE_TIMEOUT_S = 20.0


class ClusterError(RigError):
    """The Dask scheduler cannot be reached or the local cluster cannot start."""


def cores() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def default_workers(modes: Sequence[TimeMode]) -> int:
    """Concurrent runs of a local cluster: one per core when any run keeps real time
    (a real-time run wants its core to keep its own timing: the rig and the controller
    take most of one between them), twice that when every run is virtual (a virtual run
    waits on its controller's turn half the time, and nothing it measures depends on
    the host's speed)."""
    n = cores()
    return n if TimeMode.REAL in modes else 2 * n


def worker_name() -> str:
    """The Dask worker running this task (its address), or host:pid outside one."""
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


@dataclass(frozen=True, kw_only=True)
class ClusterChoice:
    """Where the runs go: ``scheduler`` an existing cluster's address (tcp://HOST:PORT);
    None: a local cluster of ``workers`` processes, every listener on 127.0.0.1, its
    dashboard at ``dashboard`` (``127.0.0.1:PORT``) or off (None)."""

    scheduler: str | None = None
    workers: int = 1
    dashboard: str | None = None

    def describe(self) -> str:
        if self.scheduler is not None:
            return f"scheduler {self.scheduler}"
        board = f", dashboard http://{self.dashboard}" if self.dashboard else ""
        return f"local cluster of {self.workers} worker(s) on {LOOPBACK}{board}"


@contextlib.contextmanager
def connect(choice: ClusterChoice) -> Iterator[Any]:
    """A Dask ``Client`` on the chosen cluster; a local cluster is closed (its worker
    processes ended) on the way out."""
    from distributed import Client, LocalCluster

    with contextlib.ExitStack() as stack:
        if choice.scheduler is not None:
            try:
                client = Client(  # type: ignore[no-untyped-call]
                    choice.scheduler, timeout=SCHEDULER_CONNECT_TIMEOUT_S
                )
            except OSError as exc:
                raise ClusterError(f"cannot reach the scheduler {choice.scheduler}: {exc}") from exc
            stack.callback(_close, client)
        else:
            cluster = LocalCluster(  # type: ignore[no-untyped-call]
                n_workers=choice.workers,
                threads_per_worker=1,
                processes=True,
                host=LOOPBACK,
                # None: no dashboard at all; an address must be on loopback (checked by the CLI)
                dashboard_address=choice.dashboard,
                worker_dashboard_address=None,
                silence_logs=logging.ERROR,
                # each worker in a process group of its own: Ctrl-C reaches the campaign only
                preload=["rig.campaign.worker_setup"],
            )
            stack.callback(_close, cluster)
            client = Client(cluster)  # type: ignore[no-untyped-call]
            stack.callback(_close, client)
        yield client


def _close(thing: Any) -> None:
    # Dask seam: closing a client or a cluster whose workers are being killed (Ctrl-C)
    # can raise timeouts or connection errors of its own; the campaign's files are
    # written after it from what finished, so a failed close is only logged.
    try:
        thing.close(timeout=CLOSE_TIMEOUT_S)
    except Exception as exc:
        logging.getLogger(__name__).warning("closing %s: %s", type(thing).__name__, exc)


@dataclass
class Submitted:
    """The runs on the cluster: their futures by run id."""

    client: Any
    futures: dict[str, Any]

    def states(self) -> dict[str, str]:
        """Run id -> pending, finished, error, cancelled or lost."""
        return {run_id: str(f.status) for run_id, f in self.futures.items()}

    def running(self) -> int:
        """How many runs a worker is on now (at most one per worker thread)."""
        try:
            processing = self.client.processing()
            info = self.client.scheduler_info(n_workers=-1)["workers"]
        except Exception:  # Dask seam: a worker just died; the next poll will see
            return 0
        return sum(
            min(len(keys), int(info.get(addr, {}).get("nthreads", 1)))
            for addr, keys in processing.items()
        )

    def error(self, run_id: str) -> str:
        """Why a run's task failed (its exception, e.g. KilledWorker)."""
        future = self.futures[run_id]
        try:
            exc = future.exception(timeout=5)
        except Exception as inner:  # Dask seam: a cancelled or lost future
            return f"{type(inner).__name__}: {inner}"
        return f"{type(exc).__name__}: {exc}"

    def cancel(self) -> None:
        with contextlib.suppress(Exception):  # Dask seam: the cluster may be going
            self.client.cancel(list(self.futures.values()), force=True)


def submit(
    client: Any, tasks: Sequence[RunTask], *, fn: Callable[[RunTask], Any], name: str
) -> Submitted:
    """Every task on the cluster, in order (Dask runs them about first come, first
    served). Keys are unique per submission, so a resumed campaign on a long-lived
    cluster never picks up an old result."""
    token = uuid.uuid4().hex[:8]
    futures = {
        t.run_id: client.submit(
            fn, t, key=f"{name}-{t.run_id}-{token}", pure=False, retries=RETRIES
        )
        for t in tasks
    }
    return Submitted(client=client, futures=futures)


def wait_for_workers(client: Any, *, n: int, timeout_s: float) -> None:
    """Until the cluster has ``n`` workers (a local cluster starts them in the
    background). Raises ClusterError after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    try:
        client.wait_for_workers(n_workers=n, timeout=max(1.0, deadline - time.monotonic()))
    except Exception as exc:  # Dask seam: its TimeoutError type differs by version
        raise ClusterError(f"the cluster has not {n} worker(s) after {timeout_s:g} s") from exc
