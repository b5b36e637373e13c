"""``dalog replay``: re-reduce a recording with other parameters into a new file."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dalog.commands._common import LenientOpt
from dalog.terminal import TerminalConsole

console = TerminalConsole()


def register(app: typer.Typer) -> None:
    app.command()(replay)


def replay(
    src: Annotated[Path, typer.Argument(help="The recording to re-reduce.")],
    out: Annotated[Path, typer.Option("-o", "--out", help="The replayed recording to write.")],
    set_: Annotated[list[str] | None, typer.Option(
        "--set", help="Changed learner parameter NAME=VALUE (repeatable).")] = None,
    learner: Annotated[str | None, typer.Option(
        help="Re-reduce with another learner (needs --cross-learner).")] = None,
    cross_learner: Annotated[bool, typer.Option(
        "--cross-learner", help="Confirm replaying with another learner than recorded.")]
    = False,
    seed: Annotated[int | None, typer.Option(help="Another seed for the draws.")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing OUT.")] = False,
    lenient: LenientOpt = False,
) -> None:
    """Re-reduce a recording with other parameters (teacher-forced) into a new file.

    Example: [bold]dalog replay S13.mcap -o S13-a02.mcap --set alpha=0.2[/bold]

    The same input and arguments give a byte-identical output. Prints the turns, the
    divergences (turns where the new policy, on the same random number, would have chosen
    otherwise), the splits and the final probabilities old vs new.
    """
    from dalog.learners import parse_set
    from dalog.present.render import print_replay_summary
    from dalog.replay.files import replay_file

    summary = replay_file(src, out, overrides=parse_set(set_ or []), learner=learner,
                          seed=seed, cross_learner=cross_learner, overwrite=force)
    print_replay_summary(summary, str(out), console)
