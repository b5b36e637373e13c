"""``dalog replicate``: every participant persona over many seeds, beside the paper."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dalog.commands._common import ClusterOpt, ForceOpt, JobsOpt, QuietOpt


def register(app: typer.Typer) -> None:
    app.command()(replicate)


def replicate(
    seeds: Annotated[int, typer.Option(help="Seeds per participant.", min=1)] = 100,
    first_seed: Annotated[int, typer.Option(help="The first seed.", min=0)] = 0,
    experiment: Annotated[list[int] | None, typer.Option(
        "--experiment", "-e", help="1 (Table II, switching) or 2 (Sec. III-D, stepwise); "
                                   "repeatable; default both.")] = None,
    set_: Annotated[list[str] | None, typer.Option(
        "--set", help="Learner parameter NAME=VALUE for every learner that has it "
                      "(repeatable).")] = None,
    out: Annotated[Path | None, typer.Option(
        "-o", "--out", help="Also write the markdown report here.")] = None,
    table: Annotated[Path | None, typer.Option(
        "--table", help="Write Table II's rows (participant, cell, paper, median, lo, hi) "
                        "as Parquet here.")] = None,
    summary: Annotated[bool, typer.Option(
        "--summary", help="Print only the score and the claims reproduced or not.")]
    = False,
    source: Annotated[Path | None, typer.Option(
        "--from", help="Score the sessions of this dataset (dalog export --dataset) "
                       "against Table II instead of simulating.", show_default=False)]
    = None,
    jobs: JobsOpt = None,
    cluster: ClusterOpt = None,
    quiet: QuietOpt = False,
    force: ForceOpt = False,
) -> None:
    """Simulate every participant of the paper and score the model against its results.

    Example: [bold]dalog replicate --seeds 100[/bold]

    Prints, for every Table II cell, the paper's value beside the simulated median and
    5-95 % interval, every claim of Sec. III-D as a check with its numbers, and the score
    (cells inside the interval, claims that hold), overall and per half of the
    participants (the split dalog fit uses). Same arguments, same report.

    Recorded sessions instead (Table II only; docs/DATA.md):
    [bold]dalog replicate --from sessions.dataset[/bold]
    """
    from dalog.learners import parse_set
    from dalog.replication.replicate import replicate as run
    from dalog.replication.simulation_files import check_target, write_frame, write_text

    for target in (out, table):
        if target is not None:
            check_target(target, force)
    if source is not None:
        from dalog.errors import ParameterError
        from dalog.replication.from_dataset import replicate_from

        if set_ or experiment not in (None, [1]):
            raise ParameterError("--from scores a dataset's Experiment 1 sessions as "
                                 "recorded: --set and --experiment 2 go without it")
        rep = replicate_from(source)
    else:
        rep = run(seeds=seeds, first_seed=first_seed, overrides=parse_set(set_ or []),
                  experiments=tuple(experiment or (1, 2)), jobs=jobs, cluster=cluster,
                  quiet=quiet)
    text = rep.markdown()
    typer.echo(rep.summary() if summary else text)
    if out is not None:
        write_text(text, out)
    if table is not None:
        write_frame(rep.table2_frame(), table)
