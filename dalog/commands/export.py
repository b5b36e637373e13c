"""``dalog export``: one table per event kind of many recordings."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dalog.commands._common import FilesArg, ForceOpt, LenientOpt
from dalog.terminal import TerminalConsole

console = TerminalConsole()


def register(app: typer.Typer) -> None:
    app.command()(export)


def export(
    files: FilesArg,
    out: Annotated[Path, typer.Option("-o", "--out", help="Output directory.")],
    fmt: Annotated[str, typer.Option("--format", "-f",
                                     help="parquet, csv or ndjson.")] = "parquet",
    force: ForceOpt = False,
    lenient: LenientOpt = False,
) -> None:
    """Export recordings as one table per event kind (many sessions concatenate).

    Example: [bold]dalog export recordings/*.mcap --format parquet -o tables/[/bold]
    """
    from dalog.recording import export_files

    for path in export_files(files, out, fmt, overwrite=force):
        console.print(str(path))
