"""Option types shared by several commands."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

FilesArg = Annotated[
    list[Path], typer.Argument(help="Recordings (.mcap).", show_default=False)]
ForceOpt = Annotated[bool, typer.Option("--force", help="Overwrite existing output.")]
JobsOpt = Annotated[int | None, typer.Option(
    "--jobs", "-j", help="Worker processes (default: the available cores).", min=1)]
ClusterOpt = Annotated[str | None, typer.Option(
    "--cluster", help="A dask.distributed scheduler address, or 'local' (dalog[cluster]).")]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")]


def _lenient(value: bool) -> bool:
    """``--lenient``: readers (and worker processes) warn once on a protocol violation."""
    if value:
        from dalog.validate_stream import LENIENT_ENV

        os.environ[LENIENT_ENV] = "1"
    return value


LenientOpt = Annotated[bool, typer.Option(
    "--lenient", callback=_lenient,
    help="Read a recording that breaks the protocol anyway: one warning, then read on "
         "(the re-reducing commands still stop where a learner cannot go on).")]
