"""Option types shared by several commands."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

FilesArg = Annotated[
    list[Path], typer.Argument(help="Recordings (.mcap).", show_default=False)]
ForceOpt = Annotated[bool, typer.Option("--force", help="Overwrite existing output.")]
JobsOpt = Annotated[int | None, typer.Option(
    "--jobs", "-j", help="Worker processes (default: the available cores; 1: none).",
    min=1)]
ClusterOpt = Annotated[str | None, typer.Option(
    "--cluster", help="A dask.distributed scheduler address (tcp://host:8786), or 'local' "
    "for a LocalCluster here (dalog[cluster]).")]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")]
