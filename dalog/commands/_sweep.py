"""``dalog sweep``: every combination of a parameter grid on every recording."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dalog.commands._common import LenientOpt
from dalog.terminal import TerminalConsole

console = TerminalConsole()


def register(app: typer.Typer) -> None:
    app.command()(sweep)


def sweep(
    files: Annotated[list[Path], typer.Argument(help="Recordings (.mcap).",
                                                show_default=False)],
    out: Annotated[Path, typer.Option("-o", "--out",
                                      help="Results: Parquet (or CSV for *.csv).")],
    grid: Annotated[list[str] | None, typer.Option(
        "--grid", "-g", help="NAME=LO:HI:N (N values from LO to HI) or NAME=V1,V2,... "
        "(repeatable, one per parameter).")] = None,
    criterion: Annotated[float, typer.Option(
        help="Probability the correct response must exceed for turns to criterion.")]
    = 0.9,
    wide: Annotated[bool, typer.Option(
        "--wide", help="One row per (file, parameter set) with a column per outcome, "
        "instead of the tidy rows.")] = False,
    jobs: Annotated[int | None, typer.Option(
        "--jobs", "-j", help="Worker processes (default: the available cores).",
        show_default=False)] = None,
    cluster: Annotated[str | None, typer.Option(
        "--cluster", help="A dask.distributed scheduler address ('local': a LocalCluster "
        "here); needs dalog[cluster].", show_default=False)] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing OUT.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    lenient: LenientOpt = False,
) -> None:
    """Re-reduce recordings (teacher-forced) with every combination of a parameter grid.

    Example: [bold]dalog sweep S*.mcap --grid alpha=0.05:0.3:6 --grid tau=0.08,0.16,0.32
    --grid split_threshold=0.6,0.7,0.8,0.9 -o results.parquet[/bold]

    Tidy rows: one per (file, parameter set, block, state, action) with the parameters,
    the set's divergences, policy change and memory pairs judged right, and the state's
    final Q and probability, split turn and turns to criterion (columns: see dalog.replay.sweep;
    --wide: one row per parameter set). Parameters not in the grid keep each file's
    recorded values. The output is the same byte for byte whatever --jobs or --cluster.
    Load the results with polars.read_parquet.
    """
    from dalog.replay.sweep import sweep_files

    summary = sweep_files(files, grid or [], out, overwrite=force, criterion=criterion,
                          layout="wide" if wide else "tidy", jobs=jobs, cluster=cluster,
                          progress=not quiet)
    console.print(f"{summary.out}: {summary.rows} rows ({summary.files} files x "
                  f"{summary.combinations} parameter sets)", soft_wrap=True)
