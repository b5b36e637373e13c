"""Progress of jobs over many files, and file lists said in a few words.

* :func:`describe_files` names up to three files and summarises longer lists: ``"1,000
  files in sims/"``, ``"12 files in 3 folders"``.
* :func:`progress` is a rich progress bar on stderr. It is shown only when stderr is a
  terminal and ``quiet`` is off, so logs and pipes get no control characters.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")


def describe_files(paths: Sequence[str | os.PathLike[str]], *, limit: int = 3,
                   noun: str = "file") -> str:
    """``a.mcap, b.mcap`` for short lists, ``1,000 files in sims/`` for long ones."""
    ps = [Path(p) for p in paths]
    if not ps:
        return f"no {noun}s"
    if len(ps) <= limit:
        return ", ".join(str(p) for p in ps)
    folders = {p.parent for p in ps}
    if len(folders) == 1:
        folder = next(iter(folders))
        if str(folder) in ("", "."):
            return f"{len(ps):,} {noun}s"
        return f"{len(ps):,} {noun}s in {folder}/"
    return f"{len(ps):,} {noun}s in {len(folders):,} folders"


def shown(quiet: bool = False) -> bool:
    """Whether a progress bar would be drawn: stderr is a terminal and not ``quiet``."""
    return not quiet and sys.stderr.isatty()


@contextlib.contextmanager
def progress(total: int, description: str, *, quiet: bool = False
             ) -> Iterator[ProgressBar]:
    """A progress bar of ``total`` steps on stderr (hidden; see :func:`shown`)."""
    if not shown(quiet) or total <= 1:
        yield ProgressBar(None, None)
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
    with bar:
        yield ProgressBar(bar, bar.add_task(description, total=total))


class ProgressBar:
    """One task of a :func:`progress` bar; does nothing when the bar is hidden."""

    def __init__(self, bar: object, task: object) -> None:
        self._bar = bar
        self._task = task

    def advance(self, steps: int = 1, *, what: str | None = None) -> None:
        """Count ``steps`` done; ``what`` becomes the bar's description."""
        if self._bar is not None:
            kw = {} if what is None else {"description": what}
            self._bar.update(self._task, advance=steps, **kw)  # type: ignore[attr-defined]

    def track(self, items: Iterable[T]) -> Iterator[T]:
        """``items``, advancing once per item after it was handled."""
        for item in items:
            yield item
            self.advance()
