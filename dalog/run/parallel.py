"""Where many independent tasks run: in this process, on every core, or on a cluster.

Every command that reads many files or runs many simulations maps a pure, picklable
function over its tasks with an :class:`Executor` from :func:`make_executor`:

* ``jobs=1``: in this process (:class:`Serial`);
* ``jobs=N`` (default: the cores this process may use): a pool of N worker processes
  (:class:`Processes`, ``forkserver`` start method, so no thread of the parent is copied
  into a child);
* ``cluster=ADDRESS``: a ``dask.distributed`` scheduler, or ``"local"`` for a
  LocalCluster on this machine (:mod:`dalog.run.cluster`, the optional extra
  ``dalog[cluster]``; imported only then).

:meth:`Executor.map` yields results **in the order of the tasks**, whatever order the
workers finish in, and keeps at most a bounded number of tasks in flight (memory stays
bounded by that, not by the number of tasks). So a command's output is the same byte for
byte whatever the executor; the tests hold every executor to that.
"""

from __future__ import annotations

import multiprocessing
import os
import warnings
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any, Protocol, TypeVar

from dalog.errors import DalogError, ParameterError, one_line_warning
from dalog.run.signals import deferred, result_of

T = TypeVar("T")
R = TypeVar("R")


def available_cores() -> int:
    """The number of cores this process may run on (its CPU affinity)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class Executor(Protocol):
    """Runs ``fn`` over tasks; results come in task order."""

    #: How many tasks run at once.
    workers: int

    def map(self, fn: Callable[[T], R], tasks: Iterable[T]) -> Iterator[R]:
        """``fn(task)`` for every task, in the order of ``tasks``."""
        ...

    def close(self) -> None:
        """Release the workers (idempotent)."""
        ...


class Serial:
    """Every task in this process, one after the other."""

    workers = 1

    def map(self, fn: Callable[[T], R], tasks: Iterable[T]) -> Iterator[R]:
        return map(fn, tasks)

    def close(self) -> None:
        pass


def _worker_init() -> None:
    """A worker's warnings are one line each, as the CLI's (``dalog: warning: ...``)."""
    warnings.showwarning = one_line_warning


def _result(future: Future[R]) -> R:
    """A worker's result; a worker that died (killed, out of memory) is one line, not
    BrokenProcessPool's traceback (the wait itself ends: the pool fails every future)."""
    from concurrent.futures.process import BrokenProcessPool

    try:
        return result_of(future)
    except BrokenProcessPool:
        raise DalogError("a worker process ended abruptly (killed, or out of memory?): "
                         "the command stops, and writes nothing") from None


class Processes:
    """A pool of worker processes; at most ``2 * workers`` tasks in flight.

    ``max_tasks_per_child``: a worker is replaced by a fresh process after that many tasks
    (for libraries that keep memory per task until their process exits, e.g. rerun's
    recording streams).
    """

    def __init__(self, workers: int, max_tasks_per_child: int | None = None) -> None:
        self.workers = workers
        self.max_tasks_per_child = max_tasks_per_child
        self._pool: ProcessPoolExecutor | None = None

    def _get(self) -> ProcessPoolExecutor:
        if self._pool is None:
            ctx = multiprocessing.get_context("forkserver")
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx,
                                             max_tasks_per_child=self.max_tasks_per_child,
                                             initializer=_worker_init)
        return self._pool

    def map(self, fn: Callable[[T], R], tasks: Iterable[T]) -> Iterator[R]:
        pool = self._get()
        window: deque[Future[R]] = deque()
        limit = 2 * self.workers
        try:
            for task in tasks:
                # (a submit may start the workers: a signal that landed while one was
                # being handed its start-up data left it to print a traceback)
                with deferred():
                    window.append(pool.submit(fn, task))
                if len(window) >= limit:
                    yield _result(window.popleft())
            while window:
                yield _result(window.popleft())
        finally:
            for f in window:
                f.cancel()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def abort(self) -> None:
        """Stop now (an interrupted command): the workers are ended, not waited for (a
        worker reading a million-turn recording would otherwise hold Ctrl-C for minutes);
        their results were to be thrown away."""
        if self._pool is not None:
            with deferred():
                # ProcessPoolExecutor has no public way to end its running tasks
                for proc in list(getattr(self._pool, "_processes", {}).values()):
                    proc.terminate()
                self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def make_executor(jobs: int | None = None, cluster: str | None = None, *,
                  max_tasks_per_child: int | None = None) -> Executor:
    """The executor of ``--jobs N`` / ``--cluster ADDRESS`` (see the module doc).

    ``max_tasks_per_child``: worker processes (even for ``jobs=1``) that are replaced
    after that many tasks (:class:`Processes`).
    """
    if cluster is not None:
        if jobs is not None:
            raise ParameterError("--jobs and --cluster exclude each other")
        try:
            import dalog.run.cluster as dask_cluster
        except ImportError as exc:
            raise ParameterError(
                f"--cluster needs the optional extra: pip install 'dalog[cluster]' ({exc})"
            ) from None
        executor: Executor = dask_cluster.connect(cluster, workers=available_cores())
        return executor
    n = available_cores() if jobs is None else jobs
    if not isinstance(n, int) or n < 1:
        raise ParameterError(f"--jobs must be a whole number >= 1, got {jobs!r}")
    if max_tasks_per_child is not None:
        return Processes(n, max_tasks_per_child)
    return Serial() if n == 1 else Processes(n)


def run_all(fn: Callable[[T], R], tasks: Iterable[T], executor: Executor | None = None,
            **kw: Any) -> list[R]:
    """``list(executor.map(fn, tasks))``, closing an executor made here from ``kw``."""
    own = executor is None
    ex = make_executor(**kw) if executor is None else executor
    try:
        return list(ex.map(fn, tasks))
    finally:
        if own:
            ex.close()
