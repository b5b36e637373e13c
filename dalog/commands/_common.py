"""Option types shared by several commands."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

FilesArg = Annotated[
    list[Path], typer.Argument(help="Recordings (.mcap).", show_default=False)]
ForceOpt = Annotated[bool, typer.Option("--force", help="Overwrite existing output.")]
JobsOpt = Annotated[int | None, typer.Option(
    "--jobs", "-j", help="Worker processes (default: every available core; 1: none).",
    show_default=False)]
ClusterOpt = Annotated[str | None, typer.Option(
    "--cluster", help="Run on a Dask cluster: a scheduler address (tcp://host:8786) or "
    "'local' (a LocalCluster here). Needs dalog[cluster].", show_default=False)]
QuietOpt = Annotated[bool, typer.Option(
    "--quiet", "-q", help="No progress bar (it is drawn only on a terminal anyway).")]
