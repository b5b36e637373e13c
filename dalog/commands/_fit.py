"""``dalog fit``: search the parameters the paper does not report for the best score."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dalog.commands._common import ClusterOpt, ForceOpt, JobsOpt, QuietOpt


def register(app: typer.Typer) -> None:
    app.command()(fit)


def fit(
    grid: Annotated[list[str] | None, typer.Option(
        "--grid", "-g", help="NAME=LO:HI:N or NAME=V1,V2,... (repeatable; default: the "
                             "grids of dalog.replication.fit.DEFAULT_GRIDS).")] = None,
    experiment: Annotated[list[int] | None, typer.Option(
        "--experiment", "-e", help="1 (switching, Table II) or 2 (stepwise, Sec. III-D); "
                                   "repeatable; default both.")] = None,
    seeds: Annotated[int, typer.Option(help="Seeds per participant and set.", min=1)] = 50,
    first_seed: Annotated[int, typer.Option(help="The first seed.", min=0)] = 1000,
    out: Annotated[Path | None, typer.Option(
        "-o", "--out", help="Also write the markdown report here.")] = None,
    jobs: JobsOpt = None,
    cluster: ClusterOpt = None,
    quiet: QuietOpt = False,
    force: ForceOpt = False,
) -> None:
    """Grid-search unreported parameters on half of the participants; score the other half.

    Example: [bold]dalog fit -e 1 --grid recall_threshold=0.1:0.7:13 --grid
    memory_update=always,memorize_only --seeds 20[/bold]

    Chooses by the score of the odd-numbered participants (fit half) and reports the
    even-numbered (held-out) half beside it, with a sensitivity table. alpha and tau may
    only move within 20 % of the paper's values.
    """
    from dalog.replication.fit import fit as run
    from dalog.replication.simulation_files import check_target, write_text

    if out is not None:
        check_target(out, force)
    result = run(experiments=tuple(experiment or (1, 2)), grid=grid or [], seeds=seeds,
                 first_seed=first_seed, jobs=jobs, cluster=cluster, quiet=quiet)
    text = result.markdown()
    typer.echo(text)
    if out is not None:
        write_text(text, out)
