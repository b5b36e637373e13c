"""``dalog info``: who, which learner, turns, events, splits, final probabilities."""

from __future__ import annotations

import typer

from dalog.commands._common import FilesArg, LenientOpt
from dalog.terminal import TerminalConsole

console = TerminalConsole()


def register(app: typer.Typer) -> None:
    app.command()(info)


def info(files: FilesArg, lenient: LenientOpt = False) -> None:
    """Summarise recordings: who, which learner, turns, events, splits, final probabilities.

    Example: [bold]dalog info recordings/stepwise-tightening.mcap[/bold]
    """
    from dalog.recording import summarize_file
    from dalog.render import print_info

    print_info([summarize_file(f) for f in files], console)
