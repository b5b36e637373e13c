"""``dalog replay``, ``dalog verify``, ``dalog diff``: re-reduction of recordings."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

console = Console()


def register(app: typer.Typer) -> None:
    app.command()(replay)
    app.command()(verify)
    app.command()(diff)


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
) -> None:
    """Re-reduce a recording with other parameters (teacher-forced) into a new file.

    Example: [bold]dalog replay S13.mcap -o S13-a02.mcap --set alpha=0.2[/bold]

    The same input and arguments give a byte-identical output. Prints the turns, the
    divergences (turns where the new policy, on the same random number, would have chosen
    otherwise), the splits and the final probabilities old vs new.
    """
    from dalog.learners import parse_set
    from dalog.render import print_replay_summary
    from dalog.replay import replay_file

    summary = replay_file(src, out, overrides=parse_set(set_ or []), learner=learner,
                          seed=seed, cross_learner=cross_learner, overwrite=force)
    print_replay_summary(summary, str(out), console)


def verify(files: Annotated[list[Path], typer.Argument(help="Recordings to verify.")]) -> None:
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


def diff(
    a: Annotated[Path, typer.Argument(help="First recording.")],
    b: Annotated[Path, typer.Argument(help="Second recording of the same inputs.")],
    fmt: Annotated[str, typer.Option("--format", "-f",
                                     help="table, csv or markdown.")] = "table",
) -> None:
    """Compare two recordings of the same inputs (e.g. a file and its replay).

    Example: [bold]dalog diff S13.mcap S13-a02.mcap --format markdown[/bold]

    Shows the first turn where the choices or the learners' own draws diverge, the split
    turns and the final probability of every block, state and action in both.
    """
    from dalog.errors import DalogError
    from dalog.render import print_diff
    from dalog.replay import diff_files

    if fmt not in ("table", "csv", "markdown"):
        raise DalogError(f"unknown format '{fmt}' (choose from table, csv, markdown)")
    print_diff(diff_files(a, b), fmt, console)
