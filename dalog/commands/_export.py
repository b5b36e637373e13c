"""``dalog export``: the tables of many recordings, as files or as a session dataset."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dalog.commands._common import (
    ClusterOpt,
    ForceOpt,
    JobsOpt,
    LenientOpt,
    ManyFilesArg,
    QuietOpt,
)
from dalog.terminal import TerminalConsole

console = TerminalConsole()


def register(app: typer.Typer) -> None:
    app.command()(export)


def export(
    files: ManyFilesArg,
    out: Annotated[Path | None, typer.Option(
        "-o", "--out", help="Output directory: one file per table.", show_default=False)]
    = None,
    dataset: Annotated[Path | None, typer.Option(
        "--dataset", help="Add the recordings to this dataset (created if new).",
        show_default=False)] = None,
    fmt: Annotated[str, typer.Option("--format", "-f",
                                     help="parquet, csv or ndjson (with -o).")] = "parquet",
    force: ForceOpt = False,
    jobs: JobsOpt = None,
    cluster: ClusterOpt = None,
    quiet: QuietOpt = False,
    lenient: LenientOpt = False,
) -> None:
    """Export recordings: one table per event kind (fixed columns, see docs/DATA.md).

    Example: [bold]dalog export recordings/*.mcap --format parquet -o tables/[/bold]

    A session dataset, appended to by every export (a file already there is skipped):
    [bold]dalog export recordings/*.mcap --dataset sessions.dataset[/bold]
    """
    from dalog.errors import ParameterError
    from dalog.run.progress import describe_files, progress
    from dalog.tables import dataset as ds
    from dalog.tables.tasks import executor_for, isolate_reading

    paths = [Path(f) for f in files]
    if (out is None) == (dataset is None):
        raise ParameterError("give either -o OUT (one file per table) or --dataset DIR")
    if dataset is not None and (fmt != "parquet" or force):
        raise ParameterError("a dataset is parquet and never overwritten: --format and "
                             "--force go with -o only")
    label = f"exporting {describe_files(paths)}"
    work = max(1, -(-len(paths) // ds.CHUNK_FILES))
    with executor_for(work, jobs, cluster, ["dalog.tables.dataset"],
                      isolate=isolate_reading(paths)) as ex, progress(
            len(paths), label, quiet=quiet) as advance:
        if dataset is not None:
            s = ds.append(dataset, paths, executor=ex, advance=advance)
        else:
            assert out is not None
            written = ds.export_folder(paths, out, fmt, overwrite=force, executor=ex,
                                       advance=advance)
    # printed once the (transient) bar is gone: it would erase a line printed under it
    if dataset is not None:
        kept = f"; {len(s.skipped):,} already there" if s.skipped else ""
        console.print(f"{s.root}: {len(s.added):,} recordings added{kept}", soft_wrap=True)
        return
    console.print(f"{out}: {len(written)} tables ({fmt}) of {describe_files(paths)}",
                  soft_wrap=True)
