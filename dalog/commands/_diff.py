"""``dalog diff``: compare two recordings of the same inputs."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dalog.commands._common import LenientOpt
from dalog.terminal import TerminalConsole

console = TerminalConsole()


def register(app: typer.Typer) -> None:
    app.command()(diff)


def diff(
    a: Annotated[Path, typer.Argument(help="First recording.")],
    b: Annotated[Path, typer.Argument(help="Second recording of the same inputs.")],
    fmt: Annotated[str, typer.Option("--format", "-f",
                                     help="table, csv or markdown.")] = "table",
    lenient: LenientOpt = False,
) -> None:
    """Compare two recordings of the same inputs (e.g. a file and its replay).

    Example: [bold]dalog diff S13.mcap S13-a02.mcap --format markdown[/bold]

    Shows the first turn where the choices or the learners' own draws diverge, the split
    turns and the final probability of every block, state and action in both.
    """
    from dalog.errors import DalogError
    from dalog.present.render import print_diff
    from dalog.replay.files import diff_files

    if fmt not in ("table", "csv", "markdown"):
        raise DalogError(f"unknown format '{fmt}' (choose from table, csv, markdown)")
    print_diff(diff_files(a, b), fmt, console)
