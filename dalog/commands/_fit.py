"""``dalog fit``: search the parameters the paper does not report for the best score."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dalog.commands._common import ClusterOpt, ForceOpt, JobsOpt, QuietOpt


def register(app: typer.Typer) -> None:
    app.command()(fit)


def fit(
    experiment: Annotated[list[int] | None, typer.Option(
        "--experiment", "-e", help="1 (switching, Table II) or 2 (stepwise, Sec. III); "
                                   "repeatable; default both.")] = None,
    unknowns: Annotated[Path | None, typer.Option(
        "--unknowns", help="The unknowns to search (default: dalog/data/unknowns.json; "
                           "docs/MODEL.md).", show_default=False)] = None,
    trials: Annotated[int, typer.Option(help="Candidates per experiment.", min=1)] = 300,
    seeds: Annotated[int, typer.Option(help="Seeds per participant and candidate.",
                                       min=1)] = 50,
    first_seed: Annotated[int, typer.Option(help="The first seed.", min=0)] = 1000,
    free_alpha_tau: Annotated[bool, typer.Option(
        "--free-alpha-tau", help="Also search alpha and tau, within 20 % of the paper's "
                                 "0.1 and 0.16 (a second, labelled fit).")] = False,
    out: Annotated[Path | None, typer.Option(
        "-o", "--out", help="Also write the markdown report here.")] = None,
    save: Annotated[Path | None, typer.Option(
        "--save", help="Write the best values as JSON here (dalog replicate --fit reads "
                       "it).", show_default=False)] = None,
    jobs: JobsOpt = None,
    cluster: ClusterOpt = None,
    quiet: QuietOpt = False,
    force: ForceOpt = False,
) -> None:
    """Search what the paper leaves out on half of the results; report the other half.

    Example: [bold]dalog fit -e 1 --trials 20 --seeds 10 --save fit.json[/bold]

    Searches the declared unknowns (learner parameters and teacher behaviours, each
    shared by a duration group) with a seeded optuna TPE sampler, choosing by Table II's
    CRPS skill over the odd-numbered participants (Experiment 1) and by the fit half of
    the claims (Experiment 2). Reports both halves, every optimum on the edge of its
    range, and a sensitivity table. alpha and tau stay at 0.1 and 0.16 unless
    --free-alpha-tau.
    """
    import msgspec

    from dalog.replication.fit import fit as run
    from dalog.replication.simulation_files import check_target, write_text

    for target in (out, save):
        if target is not None:
            check_target(target, force)
    result = run(experiments=tuple(experiment or (1, 2)), unknowns=unknowns, trials=trials,
                 seeds=seeds, first_seed=first_seed, free_alpha_tau=free_alpha_tau,
                 jobs=jobs, cluster=cluster, quiet=quiet)
    text = result.markdown()
    typer.echo(text)
    if out is not None:
        write_text(text, out)
    if save is not None:
        write_text(msgspec.json.format(msgspec.json.encode(result.to_file()),
                                       indent=2).decode() + "\n", save)
