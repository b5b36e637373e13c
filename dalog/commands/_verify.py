"""``dalog verify``: re-reduce recordings and compare with what they recorded."""

from __future__ import annotations

from pathlib import Path

import typer

from dalog.commands._common import JobsOpt, LenientOpt, ManyFilesArg, QuietOpt
from dalog.terminal import TerminalConsole

console = TerminalConsole()
#: Where the task function lives (imported once for all workers).
TASK_MODULE = "dalog.replay.files"


def register(app: typer.Typer) -> None:
    app.command()(verify)


def verify(files: ManyFilesArg, jobs: JobsOpt = None, quiet: QuietOpt = False,
           lenient: LenientOpt = False) -> None:
    """Re-reduce each file with its recorded learner, parameters and seed and compare.

    Example: [bold]dalog verify recordings/*.mcap[/bold]

    Exits 0 when every derived event matches exactly; otherwise prints the first mismatch
    (turn, topic, field, recorded, recomputed) and exits 1. Unfinished (crashed) files are
    checked up to their last complete event. Many files are verified on every core
    ([bold]--jobs[/bold]), one line each in the order given, then a summary.
    """
    from dalog.present.render import print_verify
    from dalog.replay.files import verify_file
    from dalog.run.progress import describe_files, progress
    from dalog.tables.tasks import executor_for, run

    paths = [Path(f) for f in files]
    with executor_for(len(paths), jobs, preload=[TASK_MODULE]) as ex, progress(
            len(paths), f"verifying {describe_files(paths)}", quiet=quiet) as advance:
        results = []
        for r in run(verify_file, paths, ex, advance=advance):
            print_verify([r], console)
            results.append(r)
    bad = sum(not r.ok for r in results)
    if len(paths) > 1:
        console.print(f"{describe_files(paths)}: " + (
            f"{bad:,} of {len(paths):,} MISMATCH" if bad else f"all {len(paths):,} OK"),
            soft_wrap=True)
    if bad:
        raise typer.Exit(1)
