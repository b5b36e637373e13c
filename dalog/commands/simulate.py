"""``dalog simulate``: closed-loop sessions of a simulated teacher and a learner."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

console = Console()


def register(app: typer.Typer) -> None:
    app.command()(simulate)


def simulate(
    out: Annotated[Path, typer.Option(
        "-o", "--out", help="The recording to write (a directory with --runs).")],
    teacher: Annotated[str, typer.Option(
        help="Persona name (yes-only, no-from-start, staged, tightening, patient) or a "
             "persona JSON file.")] = "tightening",
    learner: Annotated[str, typer.Option(help="Learner: switching or stepwise.")] = "stepwise",
    turns: Annotated[int | None, typer.Option(
        help="Turns per session (default: the persona's).", min=1)] = None,
    seed: Annotated[int, typer.Option(help="Seed (the first of --runs seeds).", min=0)] = 0,
    runs: Annotated[int | None, typer.Option(
        help="Write this many sessions (seeds SEED, SEED+1, ...) into the directory OUT.",
        min=1)] = None,
    set_: Annotated[list[str] | None, typer.Option(
        "--set", help="Learner parameter NAME=VALUE (repeatable).")] = None,
    teacher_set: Annotated[list[str] | None, typer.Option(
        "--teacher-set", help="Persona field NAME=VALUE (repeatable), e.g. turns=150.")]
    = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing files.")] = False,
) -> None:
    """Simulate a teacher with a learner; the file looks exactly like a live recording.

    Example: [bold]dalog simulate --teacher tightening --learner stepwise --turns 100
    --seed 7 -o S-tight.mcap[/bold]

    Many seeds: [bold]dalog simulate --teacher patient --runs 50 -o sims/[/bold]
    """
    from dalog.simulation_files import simulate_files

    written = simulate_files(
        out, persona=teacher, learner=learner, turns=turns, seed=seed, runs=runs,
        params=set_ or [], persona_overrides=teacher_set or [], overwrite=force,
        progress=runs is not None)
    if runs is None:
        console.print(f"{written[0]}: {teacher} teacher, {learner} learner, seed {seed}")
    else:
        console.print(f"{out}: {len(written)} sessions ({teacher} teacher, {learner} learner, "
                      f"seeds {seed}..{seed + len(written) - 1})")
