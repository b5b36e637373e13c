"""``dalog sweep``: every combination of a parameter grid on every recording, one row each."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

console = Console()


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
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing OUT.")] = False,
) -> None:
    """Re-reduce recordings (teacher-forced) with every combination of a parameter grid.

    Example: [bold]dalog sweep S*.mcap --grid alpha=0.05:0.3:6 --grid tau=0.08,0.16,0.32
    --grid split_threshold=0.6,0.7,0.8,0.9 -o results.parquet[/bold]

    One row per (file, parameter set): the parameters, final probabilities, split turns,
    policy change, divergences, memory pairs judged right and turns to criterion
    (columns: see dalog.sweep). Parameters not in the grid keep each file's recorded
    values. Load the results with polars.read_parquet.
    """
    from dalog.sweep import sweep_files

    summary = sweep_files(files, grid or [], out, overwrite=force, criterion=criterion)
    console.print(f"{summary.out}: {summary.rows} rows ({summary.files} files x "
                  f"{summary.combinations} parameter sets)", soft_wrap=True)
