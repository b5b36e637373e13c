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
        "--table", help="Write Table II's rows (participant, cell, paper, median, lo, hi, "
                        "and the proper scores) as Parquet here.")] = None,
    summary: Annotated[bool, typer.Option(
        "--summary", help="Print only the score and the claims reproduced or not.")]
    = False,
    fitted: Annotated[Path | None, typer.Option(
        "--fit", help="Replicate under a saved fit (dalog fit --save): its learner "
                      "parameters and teacher behaviours.", show_default=False)] = None,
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

    Prints Table II's CRPS skill against the mismatched-participant null with its
    bootstrap interval over seeds (and the cells inside the 5-95 % interval, with their
    sharp and wide hits), every Table II cell, every claim of the paper with the sentence
    it tests, the persona checks apart, each per half (the split dalog fit uses). Same
    arguments, same report. Under a saved fit: --fit FILE (dalog fit --save).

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

        if set_ or fitted or experiment not in (None, [1]):
            raise ParameterError("--from scores a dataset's Experiment 1 sessions as "
                                 "recorded: --set, --fit and --experiment 2 go without it")
        rep = replicate_from(source)
    else:
        values = None
        label = None
        if fitted is not None:
            from dalog.replication.fit import read_fit

            ff, values = read_fit(fitted)
            label = f"the fit in {fitted} ({ff.label})"
        rep = run(seeds=seeds, first_seed=first_seed, overrides=parse_set(set_ or []),
                  experiments=tuple(experiment or (1, 2)), jobs=jobs, cluster=cluster,
                  quiet=quiet, values=values, label=label)
    from dalog.replication.report import markdown

    text = markdown(rep)
    typer.echo(rep.summary() if summary else text)
    if out is not None:
        write_text(text, out)
    if table is not None:
        write_frame(rep.table2_frame(), table)
