"""``dalog info``: who, which learner, turns, events, splits, final probabilities."""

from __future__ import annotations

from pathlib import Path

import typer

from dalog.commands._common import JobsOpt, LenientOpt, ManyFilesArg, QuietOpt
from dalog.terminal import TerminalConsole

console = TerminalConsole()
#: Where the task function lives (imported once for all workers).
TASK_MODULE = "dalog.present.info"


def register(app: typer.Typer) -> None:
    app.command()(info)


def info(files: ManyFilesArg, jobs: JobsOpt = None, quiet: QuietOpt = False,
         lenient: LenientOpt = False) -> None:
    """Summarise recordings: who, which learner, turns, events, splits, final probabilities.

    Example: [bold]dalog info recordings/tightening-stepwise.mcap[/bold]

    Many files are read on every core ([bold]--jobs[/bold]); the output is the same.
    """
    from dalog.present.info import summarize_file
    from dalog.present.render import print_info
    from dalog.run.progress import describe_files, progress
    from dalog.tables.tasks import executor_for, run

    paths = [Path(f) for f in files]
    with executor_for(len(paths), jobs, preload=[TASK_MODULE]) as ex, progress(
            len(paths), f"reading {describe_files(paths)}", quiet=quiet) as advance:
        infos = list(run(summarize_file, paths, ex, advance=advance))
    print_info(infos, console)
