"""The distributed engine: dalog's tasks on a Dask cluster (the only module importing dask).

``connect(address)`` returns an :class:`~dalog.run.parallel.Executor` whose ``map`` runs a
pure, picklable function over tasks on a ``dask.distributed`` cluster and yields the
results in task order, with at most ``2 * workers`` tasks in flight: the results, and so
every output, are the same as with ``--jobs 1``, bit for bit.

* ``"local"`` starts a LocalCluster on this machine (one single-threaded worker process
  per available core) and stops it on ``close()``;
* any other address (``tcp://host:8786``, ``host:8786``) is a running scheduler
  (``dask scheduler`` on one machine, ``dask worker tcp://host:8786`` on each of the
  others). Workers need dalog installed and must see the recordings at the same paths
  (a shared file system); the results come back to this process, which writes them.

A worker that dies mid-task has its tasks re-run elsewhere by the scheduler (tasks are
pure, so the result does not change); a task that kills
``distributed.scheduler.allowed-failures`` workers (3 by default) fails the command.
An address that cannot be reached within ``timeout`` seconds is one line
(:class:`~dalog.errors.ClusterError`).

Install with ``pip install 'dalog[cluster]'`` (``dask[distributed]``).
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TypeVar

from distributed import Client, Future, LocalCluster
from distributed.client import FutureCancelledError
from distributed.scheduler import KilledWorker

from dalog.errors import ClusterError
from dalog.run.signals import result_of

T = TypeVar("T")
R = TypeVar("R")

#: Seconds to wait for a scheduler before giving up.
CONNECT_TIMEOUT = 5.0


class DaskExecutor:
    """Tasks on a Dask cluster, results in task order (see the module docstring)."""

    def __init__(self, client: Client, cluster: LocalCluster | None = None) -> None:
        self._client = client
        self._cluster = cluster
        info = client.scheduler_info()
        self.address: str = client.scheduler.address
        #: How many tasks run at once: the workers' threads when connecting (at least 1).
        self.workers = max(1, sum(w.get("nthreads", 1) for w in info["workers"].values()))

    @property
    def client(self) -> Client:
        """The ``dask.distributed`` client (for what dalog itself does not do)."""
        return self._client

    def map(self, fn: Callable[[T], R], tasks: Iterable[T]) -> Iterator[R]:
        window: deque[Future] = deque()
        limit = 2 * self.workers
        try:
            for task in tasks:
                window.append(self._client.submit(fn, task, pure=False))
                if len(window) >= limit:
                    yield self._result(window.popleft())
            while window:
                yield self._result(window.popleft())
        finally:
            if window:
                self._client.cancel(list(window))

    def _result(self, future: Future) -> Any:
        try:
            return result_of(future)
        except KilledWorker as exc:
            raise ClusterError(f"a task killed the Dask workers that ran it: {exc}") from None
        except FutureCancelledError:
            raise ClusterError(f"the Dask cluster at {self.address} cancelled a task "
                               "(was it shut down?)") from None

    def close(self) -> None:
        client, cluster = self._client, self._cluster
        self._cluster = None
        client.close()
        if cluster is not None:
            cluster.close()


def connect(address: str, *, workers: int, timeout: float = CONNECT_TIMEOUT) -> DaskExecutor:
    """An executor on the cluster at ``address``, or on a new LocalCluster of ``workers``
    processes (``"local"``; :func:`dalog.run.parallel.make_executor` gives one per
    available core)."""
    if address == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                               processes=True, dashboard_address=":0",
                               silence_logs=logging.ERROR)
        return DaskExecutor(Client(cluster), cluster)
    try:
        client = Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        why = " ".join(str(exc).split()) or type(exc).__name__
        raise ClusterError(f"cannot reach a Dask scheduler at {address!r} within "
                           f"{timeout:g} s ({why})") from None
    return DaskExecutor(client)
