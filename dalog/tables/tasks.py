"""Running one pure function over many tasks for a command: the executor of ``--jobs`` /
``--cluster`` sized to the work, the workers' warnings raised in the parent, progress.

A worker's warnings (an unfinished recording, ...) come back with its result and are
raised again here in task order, so stderr is the same whatever the executor.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from typing import Final, Generic, TypeVar

from dalog.run.parallel import Executor, Processes, Serial, available_cores, make_executor

T = TypeVar("T")
R = TypeVar("R")
PathLike = str | os.PathLike[str]


@contextmanager
def executor_for(tasks: int, jobs: int | None, cluster: str | None = None,
                 preload: Sequence[str] = (), *, isolate: bool = False) -> Iterator[Executor]:
    """The executor of ``--jobs``/``--cluster`` for ``tasks`` tasks (never more worker
    processes than tasks: one task runs in this process), closed after use.

    ``preload``: modules the tasks need, imported once by the process the workers are
    forked from rather than by every worker (a pool starts in about half the time).
    ``isolate``: even one task runs in a worker process unless ``--jobs 1`` was asked
    for, so that what the task allocated goes back to the system when the worker ends,
    before this process goes on (reading a long recording into a scratch dataset leaves
    about 150 MB that the query or the writing after it would add to; see
    :data:`ISOLATE_BYTES`).
    """
    asked = jobs
    if cluster is None and (jobs is None or jobs >= 1):
        jobs = min(available_cores() if jobs is None else jobs, max(1, tasks))
        if (jobs > 1 or isolate) and preload:
            multiprocessing.set_forkserver_preload(list(preload))
    ex = (Processes(1) if isolate and asked is None and cluster is None and jobs == 1
          else make_executor(jobs, cluster))
    if isinstance(ex, Processes):  # the process workers fork from starts meanwhile
        from multiprocessing import forkserver

        threading.Thread(target=forkserver.ensure_running, daemon=True).start()
    try:
        yield ex
    except BaseException:
        if isinstance(ex, Processes):
            ex.abort()
        else:
            ex.close()
        raise
    ex.close()


#: Recordings of at least this many bytes together are read in a worker process even
#: when one task would run here (``executor_for(isolate=True)``): below it the
#: worker's start (about 0.3 s) costs more than the memory it gives back.
ISOLATE_BYTES: Final = 32 << 20


def isolate_reading(paths: Sequence[PathLike], at_least: int = ISOLATE_BYTES) -> bool:
    """Whether reading ``paths`` should happen in a worker: ``at_least`` bytes together
    (:data:`ISOLATE_BYTES` unless a command knows its own threshold)."""
    total = 0
    for p in paths:
        try:
            total += os.stat(p).st_size
        except OSError:
            continue
    return total >= at_least


class WithWarnings(Generic[T, R]):
    """``fn``, returning the warnings it raised with its result (picklable)."""

    def __init__(self, fn: Callable[[T], R]) -> None:
        self.fn = fn

    def __call__(self, task: T) -> tuple[R, list[tuple[str, type[Warning]]]]:
        caught: list[warnings.WarningMessage] = []
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                result = self.fn(task)
        except BaseException:
            # its error is its one line; but a protocol violation read past (--lenient) is
            # shown before it: the warning, then where the learner could not go on
            from dalog.mcap import ProtocolViolationWarning

            for w in caught:
                if issubclass(w.category, ProtocolViolationWarning):
                    warnings.warn(w.message, w.category, stacklevel=2)
            raise
        return result, [(str(w.message), w.category) for w in caught]


def run(fn: Callable[[T], R], tasks: Iterable[T], executor: Executor | None = None, *,
        advance: Callable[[int], None] | None = None,
        sizes: Sequence[int] | None = None) -> Iterator[R]:
    """``fn(task)`` for every task, in task order, on ``executor`` (default: here); the
    workers' warnings raised here; ``advance(size)`` after each (``sizes``: default 1)."""
    results = (executor or Serial()).map(WithWarnings(fn), tasks)
    for i, (result, caught) in enumerate(results):
        for message, category in caught:
            warnings.warn(message, category, stacklevel=2)
        if advance is not None:
            advance(1 if sizes is None else sizes[i])
        yield result
