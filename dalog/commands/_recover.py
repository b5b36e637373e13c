"""``dalog recover``: a finished, indexed copy of an unfinished recording."""

from __future__ import annotations

import warnings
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
    byte ranges of damaged records that were skipped; and where the session stopped: a
    turn the cut left open (begun or decided, not rewarded) is kept as it is (no reward is
    invented, no decision the robot acted on is dropped), and a session without its end
    is said to be one.
    """
    from dalog.mcap import ProtocolViolationWarning, read_events
    from dalog.mcap import recover as recover_file
    from dalog.record.open_turn import open_turn

    report = recover_file(src, out, overwrite=force)
    with warnings.catch_warnings():  # (the source was checked: warned once, if lenient)
        warnings.simplefilter("ignore", ProtocolViolationWarning)
        # a copy with damaged bytes left out can break the protocol where they were
        last = open_turn(read_events(out, lenient=True))
    line = report.line()
    if last.open is not None:
        line += f"; {last.open.line()}"
    if not last.closed:
        line += f"; the session has no end (cut after {last.judged} judged turns)"
    console.print(line, soft_wrap=True, markup=False, highlight=False)
