"""Progress of long jobs, and short names for long lists of files (stderr only).

:func:`progress` shows a rich progress bar on stderr while a job over many files or runs
goes on; it is hidden when stderr is not a terminal (a pipe, a log file, CI) and under
``--quiet``, so scripted output stays clean. :func:`describe_files` names a list of files
the way a person would ("1,000 files in sims/"), for messages and summaries.
"""

from __future__ import annotations

import sys
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path


def show_progress(quiet: bool = False) -> bool:
    """Whether a progress bar should be drawn: stderr is a terminal and not ``quiet``."""
    return not quiet and sys.stderr.isatty()


@contextmanager
def progress(total: int, label: str, *, quiet: bool = False) -> Iterator[Callable[[int], None]]:
    """A context giving ``advance(n=1)``; draws a bar on stderr when :func:`show_progress`."""
    if not show_progress(quiet) or total <= 1:
        yield _no_progress
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                   TimeElapsedColumn(), TimeRemainingColumn(),
                   console=Console(stderr=True), transient=True)
    task = bar.add_task(label, total=total)
    def advance(n: int = 1) -> None:
        bar.advance(task, n)

    with bar:
        yield advance


def _no_progress(n: int = 1) -> None:
    """What :func:`progress` yields when nothing is drawn."""


def describe_files(paths: Sequence[str | Path], limit: int = 3) -> str:
    """``a.mcap, b.mcap`` for a few files; ``1,000 files in sims/`` (or ``in 3 folders``)
    for many."""
    if len(paths) <= limit:
        return ", ".join(str(p) for p in paths)
    folders = Counter(str(Path(p).parent) for p in paths)
    if len(folders) == 1:
        (folder,) = folders
        where = "the current folder" if folder == "." else f"{folder}/"
        return f"{len(paths):,} files in {where}"
    return f"{len(paths):,} files in {len(folders):,} folders"
