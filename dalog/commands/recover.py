"""``dalog recover``: a finished, indexed copy of an unfinished recording."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dalog.commands._common import ForceOpt, LenientOpt
from dalog.terminal import TerminalConsole

console = TerminalConsole()


def register(app: typer.Typer) -> None:
    app.command()(recover)


def recover(
    src: Annotated[Path, typer.Argument(help="An unfinished (crashed) recording.")],
    out: Annotated[Path, typer.Option("-o", "--out", help="The finished copy to write.")],
    force: ForceOpt = False,
    lenient: LenientOpt = False,
) -> None:
    """Write a finished, indexed copy of an unfinished recording; never touches the input.

    Example: [bold]dalog recover crashed.mcap -o crashed-recovered.mcap[/bold]

    Prints what was not copied: the trailing bytes of an incomplete last group, and the
    byte ranges of damaged records that were skipped.
    """
    from dalog.mcap import recover as recover_file

    report = recover_file(src, out, overwrite=force)
    console.print(report.line(), soft_wrap=True, markup=False, highlight=False)
