"""``dalog table``: the paper's tables of many recordings (Table I, Table II, curves, ...).

The tables are computed by :mod:`dalog.tables.kinds` (over a dataset or over recordings, a
batch of sessions at a time) and shown as a rich table (default, one per learner for
``outcomes``) or written as markdown, csv or parquet (written under a temporary name,
then renamed).
"""

from __future__ import annotations

import sys
from collections.abc import Iterator, Sequence
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from dalog.commands._common import JobsOpt, LenientOpt, QuietOpt, complete_files
from dalog.errors import OutputExistsError, ParameterError
from dalog.tables import What

if TYPE_CHECKING:
    import polars as pl

    from dalog.tables.kinds import Context


class Format(StrEnum):
    table = "table"
    markdown = "markdown"
    csv = "csv"
    parquet = "parquet"


def register(app: typer.Typer) -> None:
    """Add ``dalog table`` to ``app``."""
    app.command(name="table")(table)


def _check_out(out: Path | None, fmt: Format, force: bool, inputs: Sequence[Path]) -> None:
    if fmt is Format.parquet and out is None:
        raise ParameterError("--format parquet needs an output file (-o OUT)")
    if fmt is Format.table and out is not None:
        raise ParameterError("--format table prints to the terminal; write a file with "
                             "--format markdown, csv or parquet")
    if out is None:
        return
    if out.exists() and any(out.resolve() == f.resolve() for f in inputs):
        raise OutputExistsError(f"{out}: is one of the input recordings")
    from dalog.run import fsio

    fsio.check_output(out, overwrite=True, inputs=inputs)  # the same inode as an input
    if out.is_dir():
        raise OutputExistsError(f"{out}: is a directory")
    if out.exists() and not force:
        raise OutputExistsError(f"{out}: already exists (use --force to overwrite)")


def _terminal_columns(df: pl.DataFrame) -> pl.DataFrame:
    """Leave out columns that say nothing on a terminal (the files keep them all):
    ``file`` when each participant has one file, ``learner`` when there is one learner,
    ``at_turn`` when it is every session's last turn."""
    drop = []
    if {"file", "participant"} <= set(df.columns) and df.height and (
            df.select("participant", "file").unique().height
            == df["participant"].n_unique() == df["file"].n_unique()):
        drop.append("file")
    if "learner" in df.columns and df["learner"].n_unique() == 1:
        drop.append("learner")
    if {"at_turn", "turns"} <= set(df.columns) and (df["at_turn"] == df["turns"]).all():
        drop.append("at_turn")
    return df.drop(drop)


def _rich_tables(what: What, df: pl.DataFrame, ctx: Context | None = None,
                 at_turn: int | None = None) -> list[object]:
    from rich.table import Table

    def cell(v: object) -> str:
        if v is None:
            return ""
        if isinstance(v, float):
            return f"{v:.3f}"
        return str(v)

    if what is What.outcomes and ctx is not None and df.height:
        # One table per learner; the stepwise learner's many states go one per row.
        parts = []
        for lrn in df["learner"].unique(maintain_order=True).to_list():
            wide = ctx.outcomes(at_turn, lrn)
            if wide.width > 12:
                wide = ctx.outcomes(at_turn, lrn, by_state=True)
            parts.append((f"outcomes: {lrn}", wide))
    else:
        parts = [(what.value, df)]
    out: list[object] = []
    for title, part in parts:
        part = _terminal_columns(part)
        tab = Table(title=title, title_justify="left",
                    caption=None if part.height else "no rows")
        for c in part.columns:
            numeric = part.schema[c].is_numeric()
            tab.add_column(c, justify="right" if numeric else "left")
        for row in part.iter_rows():
            tab.add_row(*(cell(v) for v in row))
        out.append(tab)
    return out


def _write(parts: Iterator[pl.DataFrame], fmt: Format, out: Path | None,
           overwrite: bool) -> None:
    """Write a table part by part (csv, parquet), or whole (markdown), to stdout or to
    ``out`` (:mod:`dalog.run.fsio`: it appears only when complete)."""
    import polars as pl

    from dalog.analysis import to_markdown
    from dalog.run import fsio
    from dalog.terminal import terminal_text

    if fmt is Format.markdown:
        text = to_markdown(pl.concat(list(parts), how="diagonal_relaxed"))
        parts = iter(())
        if out is None:
            sys.stdout.write(terminal_text(text))
            return
    if out is None:
        for i, part in enumerate(parts):
            sys.stdout.write(terminal_text(part.write_csv(include_header=i == 0)))
        return
    if fmt is Format.parquet:
        from dalog.tables.files import write_parts

        with fsio.atomic_path(out, overwrite=overwrite) as tmp:
            write_parts(parts, tmp, "parquet")
        return
    with fsio.atomic_output(out, overwrite=overwrite) as stream:
        if fmt is Format.markdown:
            stream.write(text.encode())
        for i, part in enumerate(parts):
            part.write_csv(stream, include_header=i == 0)


def table(
    what: Annotated[What, typer.Argument(
        help="utterances (Table I), outcomes (Table II), curves (Figs. 8-10), tightening "
             "or stages (of the No-ratio).", show_default=False)],
    files: Annotated[list[str] | None, typer.Argument(
        help="Recordings (.mcap); or give --from DATASET.", metavar="FILE", show_default=False,
        autocompletion=complete_files)] = None,
    source: Annotated[Path | None, typer.Option(
        "--from", help="A dataset (dalog export --dataset) instead of recordings.",
        show_default=False)] = None,
    fmt: Annotated[Format, typer.Option("--format", "-f", help="How to show the table.")]
    = Format.table,
    out: Annotated[Path | None, typer.Option(
        "-o", "--out", help="Write to this file (needed for parquet).")] = None,
    at_turn: Annotated[int | None, typer.Option(
        "--at-turn", help="outcomes: the probabilities after this turn, not at the end.")]
    = None,
    max_utterances: Annotated[int | None, typer.Option(
        "--max-utterances", help="stages: the most utterances with one particle in one "
        "session that it segments (default 50,000; 0: no limit; time grows with its "
        "square).", show_default=False)] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing OUT.")]
    = False,
    jobs: JobsOpt = None,
    quiet: QuietOpt = False,
    lenient: LenientOpt = False,
) -> None:
    """Tables of many recordings (the paper's Tables I-II, Figs. 3 and 8-10), by participant.

    Example: [bold]dalog table outcomes recordings/*.mcap --at-turn 68 --format markdown[/bold]

    Over a dataset: [bold]dalog table utterances --from sessions.dataset[/bold]

    utterances: turns, Yes/No-utterances per particle (Table I), duration group.
    outcomes: key action probabilities at the end or after --at-turn (Table II).
    curves: every action's probability by turn (Figs. 8-10), sessions in the order given.
    tightening: + then - for the same situation and the same robot response.
    stages: change points of the No-ratio per particle (Fig. 3).
    """
    import polars as pl

    from dalog.tables.kinds import Context, check_at_turn, compute, dataset_of, stage_limit

    inputs = [Path(f) for f in files or []]
    check_at_turn(what, at_turn)
    limit = stage_limit(what, max_utterances)
    _check_out(out, fmt, force, inputs)
    with dataset_of(what, inputs, source, jobs=jobs, quiet=quiet) as data:
        ctx = Context(data, what)
        result = compute(what, ctx, at_turn, max_utterances=limit)
        parts = iter([result]) if isinstance(result, pl.DataFrame) else result
        if fmt is Format.table:
            from dalog.terminal import TerminalConsole

            df = pl.concat(list(parts), how="diagonal_relaxed")
            console = TerminalConsole()
            for renderable in _rich_tables(what, df, ctx, at_turn):
                console.print(renderable)
            return
        _write(parts, fmt, out, force)
