"""Option types shared by several commands."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

FilesArg = Annotated[
    list[Path], typer.Argument(help="Recordings (.mcap).", show_default=False)]


def complete_files(incomplete: str) -> list[str]:
    """Shell completion of a file argument: the paths that start with ``incomplete``."""
    import glob
    import os

    return [p + ("/" if os.path.isdir(p) else "")
            for p in sorted(glob.glob(glob.escape(incomplete) + "*"))]


#: Many recordings: plain strings to the parser (typer converts each ``Path`` through a
#: validator of its own: 0.1-0.2 s per 1,000 arguments), completed as files.
ManyFilesArg = Annotated[list[str], typer.Argument(
    help="Recordings (.mcap).", metavar="FILE", show_default=False,
    autocompletion=complete_files)]
ForceOpt = Annotated[bool, typer.Option("--force", help="Overwrite existing output.")]
JobsOpt = Annotated[int | None, typer.Option(
    "--jobs", "-j", help="Worker processes (default: the available cores; 1: none).",
    min=1)]
ClusterOpt = Annotated[str | None, typer.Option(
    "--cluster", help="A dask.distributed scheduler address (tcp://host:8786), or 'local' "
    "for a LocalCluster here (dalog[cluster]).")]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")]


def _lenient(value: bool) -> bool:
    """``--lenient``: readers (and worker processes) warn once on a protocol violation."""
    if value:
        from dalog.reduce.check import LENIENT_ENV

        os.environ[LENIENT_ENV] = "1"
    return value


LenientOpt = Annotated[bool, typer.Option(
    "--lenient", callback=_lenient,
    help="Read a recording that breaks the protocol anyway: one warning, then read on "
         "(the re-reducing commands still stop where a learner cannot go on).")]

#: The options of a live session (``record``, ``study``): who learns, with what.
LearnerOpt = Annotated[str, typer.Option(help="Learner: switching or stepwise.")]
SeedOpt = Annotated[int | None, typer.Option(
    help="Seed of the learner's draws (default: a fresh one, recorded).")]
SetOpt = Annotated[list[str] | None, typer.Option(
    "--set", help="Learner parameter NAME=VALUE (repeatable), e.g. alpha=0.2.")]
ExperimentOpt = Annotated[str, typer.Option(help="Experiment name.")]
WorldOpt = Annotated[Path | None, typer.Option(help="A world file (default: the paper's).")]
LexiconOpt = Annotated[Path | None, typer.Option(help="A lexicon file (default: dalog's).")]
