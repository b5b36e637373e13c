"""The ``dalog`` command line. It only parses arguments and calls library functions.

Every user error is a :class:`dalog.errors.DalogError`: :func:`main` prints its one line
to stderr as ``dalog: error: ...`` and exits non-zero, without a traceback.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console

from dalog import __version__
from dalog.errors import DalogError

app = typer.Typer(
    name="dalog",
    help="Record, re-reduce, inspect and analyse sessions of a robot learning dialogue acts.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode="rich",
)

console = Console()

FilesArg = Annotated[
    list[Path], typer.Argument(help="Recordings (.mcap).", show_default=False)]
ForceOpt = Annotated[bool, typer.Option("--force", help="Overwrite existing output.")]


def _version(value: bool) -> None:
    if value:
        console.print(f"dalog {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """dalog: experiment logger and analyser for robots learning dialogue acts."""


@app.command()
def info(files: FilesArg) -> None:
    """Summarise recordings: who, which learner, turns, events, splits, final probabilities.

    Example: [bold]dalog info recordings/stepwise-tightening.mcap[/bold]
    """
    from dalog.recording import summarize_file
    from dalog.render import print_info

    print_info([summarize_file(f) for f in files], console)


@app.command()
def export(
    files: FilesArg,
    out: Annotated[Path, typer.Option("-o", "--out", help="Output directory.")],
    fmt: Annotated[str, typer.Option("--format", "-f",
                                     help="parquet, csv or ndjson.")] = "parquet",
    force: ForceOpt = False,
) -> None:
    """Export recordings as one table per event kind (many sessions concatenate).

    Example: [bold]dalog export recordings/*.mcap --format parquet -o tables/[/bold]
    """
    from dalog.recording import export_files

    for path in export_files(files, out, fmt, overwrite=force):
        console.print(str(path))


@app.command()
def schemas(
    write: Annotated[bool, typer.Option("--write", help="Regenerate schemas/.")] = False,
    check: Annotated[bool, typer.Option("--check",
                                        help="Fail when schemas/ is out of date.")] = False,
    directory: Annotated[Path | None, typer.Option(
        "--dir", help="Schema directory (default: the source tree's schemas/).")] = None,
) -> None:
    """List, write (--write) or check (--check) the JSON Schemas of every event type.

    Example: [bold]dalog schemas --check[/bold]
    """
    from dalog import schemas_io
    from dalog.codec import expected_schema_files

    d = directory or schemas_io.default_schema_dir()
    if write:
        for p in schemas_io.write(d):
            console.print(str(p))
    elif check:
        schemas_io.check(d)
        console.print(f"{d}: up to date ({len(expected_schema_files())} schemas)")
    else:
        for name in expected_schema_files():
            console.print(name)


@app.command()
def recover(
    src: Annotated[Path, typer.Argument(help="An unfinished (crashed) recording.")],
    out: Annotated[Path, typer.Option("-o", "--out", help="The finished copy to write.")],
    force: ForceOpt = False,
) -> None:
    """Write a finished, indexed copy of an unfinished recording; never touches the input.

    Example: [bold]dalog recover crashed.mcap -o crashed-recovered.mcap[/bold]
    """
    from dalog.mcap_io import recover as recover_file

    report = recover_file(src, out, overwrite=force)
    console.print(f"{out}: {report.messages} messages kept, "
                  f"{report.trailing_bytes} trailing bytes dropped")


def _register_commands() -> None:
    """Commands that live in ``dalog.commands`` (each module has ``register(app)``)."""
    from dalog.commands import record, replay, simulate, sweep, table, view

    for module in (record, simulate, replay, sweep, view, table):
        module.register(app)


_register_commands()


def _one_line_warning(message: Any, category: type[Warning], filename: str, lineno: int,
                      file: Any = None, line: str | None = None) -> None:
    sys.stderr.write(f"dalog: warning: {message}\n")


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the app, turning dalog errors into one line and an exit code."""
    warnings.showwarning = _one_line_warning
    try:
        app(args=argv)
    except DalogError as exc:
        sys.stderr.write(f"dalog: error: {exc}\n")
        sys.exit(exc.exit_code)
