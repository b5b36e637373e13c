"""``dalog simulate``: closed-loop sessions of a simulated teacher and a learner."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from dalog.commands._common import ClusterOpt, JobsOpt, QuietOpt

console = Console()


def register(app: typer.Typer) -> None:
    app.command()(simulate)


def simulate(
    out: Annotated[Path, typer.Option(
        "-o", "--out", help="The recording to write; with --runs a directory of recordings, "
                            "or a table (.parquet, .csv) with one row per session.")],
    teacher: Annotated[str, typer.Option(
        help="Persona: a participant of the paper (P1..P14, S1..S12), an alias (yes-only, "
             "no-from-start, staged, tightening, patient) or a persona JSON file.")]
    = "tightening",
    learner: Annotated[str, typer.Option(help="Learner: switching or stepwise.")] = "stepwise",
    turns: Annotated[int | None, typer.Option(
        help="Turns per session (default: the persona's; its counts are scaled).",
        min=1)] = None,
    seed: Annotated[int, typer.Option(help="Seed (the first of --runs seeds).", min=0)] = 0,
    runs: Annotated[int | None, typer.Option(
        help="Simulate this many sessions (seeds SEED, SEED+1, ...).", min=1)] = None,
    set_: Annotated[list[str] | None, typer.Option(
        "--set", help="Learner parameter NAME=VALUE (repeatable).")] = None,
    teacher_set: Annotated[list[str] | None, typer.Option(
        "--teacher-set", help="Persona field NAME=VALUE (repeatable), e.g. turns=150.")]
    = None,
    jobs: JobsOpt = None,
    cluster: ClusterOpt = None,
    quiet: QuietOpt = False,
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing files.")] = False,
) -> None:
    """Simulate a teacher with a learner; the file looks exactly like a live recording.

    Example: [bold]dalog simulate --teacher S1 --learner stepwise --seed 7 -o S1.mcap[/bold]

    Many seeds as recordings: [bold]dalog simulate --teacher patient --runs 50 -o sims/[/bold]

    Many seeds as a table (the vectorised closed loop, one row per session): [bold]dalog
    simulate --teacher P2 --learner switching --runs 10000 -o P2.parquet[/bold]
    """
    from dalog.errors import ParameterError
    from dalog.replication.simulation_files import simulate_files

    if turns is not None and any(t.split("=", 1)[0].strip() == "turns"
                                 for t in teacher_set or []):
        raise ParameterError("--turns and --teacher-set turns=... both set the number of "
                             "turns: give one")

    written = simulate_files(
        out, persona=teacher, learner=learner, turns=turns, seed=seed, runs=runs,
        params=set_ or [], persona_overrides=teacher_set or [], overwrite=force,
        progress_bar=runs is not None and not quiet, jobs=jobs, cluster=cluster)
    if runs is None:
        console.print(f"{written[0]}: {teacher} teacher, {learner} learner, seed {seed}")
    elif len(written) == 1 and written[0] == out and not out.is_dir():
        console.print(f"{out}: {runs} sessions, one row each ({teacher} teacher, {learner} "
                      f"learner, seeds {seed}..{seed + runs - 1})")
    else:
        console.print(f"{out}: {len(written)} sessions ({teacher} teacher, {learner} learner, "
                      f"seeds {seed}..{seed + len(written) - 1})")
