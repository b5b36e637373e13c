"""``dalog verify``: re-derive every derived event of recordings and compare."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dalog.commands._common import LenientOpt
from dalog.terminal import TerminalConsole

console = TerminalConsole()


def register(app: typer.Typer) -> None:
    app.command()(verify)


def verify(files: Annotated[list[Path], typer.Argument(help="Recordings to verify.")],
           lenient: LenientOpt = False) -> None:
    """Re-reduce each file with its recorded learner, parameters and seed and compare.

    Example: [bold]dalog verify recordings/*.mcap[/bold]

    Exits 0 when every derived event matches exactly; otherwise prints the first mismatch
    (turn, topic, field, recorded, recomputed) and exits 1. Unfinished (crashed) files are
    checked up to their last complete event.
    """
    from dalog.render import print_verify
    from dalog.replay import verify_file

    results = [verify_file(f) for f in files]
    print_verify(results, console)
    if not all(r.ok for r in results):
        raise typer.Exit(1)
