"""``dalog table``: the paper's tables of many recordings (Table I, Table II, curves, ...).

Reads recordings through :mod:`dalog.mcap`, builds the export tables
(:func:`dalog.export.tables`) and computes one :mod:`dalog.analysis` table, shown as a
rich table (default, one per learner for ``outcomes``) or written as markdown, csv or
parquet. Rows are sorted by participant, then file.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from dalog.commands._common import LenientOpt
from dalog.errors import FileFormatError, OutputExistsError, ParameterError

if TYPE_CHECKING:
    import polars as pl


class What(StrEnum):
    utterances = "utterances"
    outcomes = "outcomes"
    curves = "curves"
    tightening = "tightening"
    stages = "stages"


class Format(StrEnum):
    table = "table"
    markdown = "markdown"
    csv = "csv"
    parquet = "parquet"


def register(app: typer.Typer) -> None:
    """Add ``dalog table`` to ``app``."""
    app.command(name="table")(table)


def read_tables(files: Sequence[Path]) -> dict[str, pl.DataFrame]:
    """The export tables of ``files`` concatenated (``file`` = the file name, or the path
    as given when two files share a name)."""
    from dalog import export
    from dalog.mcap import open_recording

    seen: set[Path] = set()
    for f in files:
        if not f.exists():
            raise FileFormatError(f"{f}: no such file")
        if f.is_dir():
            raise FileFormatError(f"{f}: is a directory, not a recording")
        if f.resolve() in seen:
            raise ParameterError(f"{f}: given twice")
        seen.add(f.resolve())
    by_name = len({f.name for f in files}) == len(files)
    per = []
    for f in files:
        rec = open_recording(f)
        per.append(export.tables(((m.event, m.log_time_ns) for m in rec.messages()),
                                 file=f.name if by_name else str(f)))
    return export.concat_tables(per)


def compute(what: What, tabs: dict[str, pl.DataFrame], at_turn: int | None = None
            ) -> pl.DataFrame:
    """The table ``what`` of the recordings' tables, sorted by participant."""
    from dalog import analysis as an

    if at_turn is not None and what is not What.outcomes:
        raise ParameterError(f"--at-turn applies to 'outcomes' only, not to '{what.value}'")
    if at_turn is not None and at_turn < 0:
        raise ParameterError(f"--at-turn = {at_turn} is out of range: allowed turns >= 0")
    t = an.with_turns(tabs)
    if what is What.utterances:
        groups = an.durations(t).select("file", "group")
        return an.utterance_table(t).join(groups, on="file", how="left")
    if what is What.outcomes:
        return an.outcome_table(t, at_turn=at_turn)
    if what is What.curves:
        return an.curves(t).sort("participant", "file", "block", "state", "action", "turn")
    if what is What.tightening:
        return an.tightening(t)
    return an.stages(t)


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


def _rich_tables(what: What, df: pl.DataFrame, tabs: dict[str, pl.DataFrame] | None = None,
                 at_turn: int | None = None) -> list[object]:
    from rich.table import Table

    def cell(v: object) -> str:
        if v is None:
            return ""
        if isinstance(v, float):
            return f"{v:.3f}"
        return str(v)

    if what is What.outcomes and tabs is not None and df.height:
        from dalog import analysis as an

        # One table per learner; the stepwise learner's many states go one per row.
        parts = []
        for lrn in df["learner"].unique(maintain_order=True).to_list():
            sub = an.of_learner(tabs, lrn)
            wide = an.outcome_table(sub, at_turn=at_turn)
            if wide.width > 12:
                wide = an.outcome_table(sub, at_turn=at_turn, by_state=True)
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


def table(
    what: Annotated[What, typer.Argument(
        help="utterances (Table I), outcomes (Table II), curves (Figs. 8-10), tightening "
             "or stages (of the No-ratio).", show_default=False)],
    files: Annotated[list[Path], typer.Argument(help="Recordings (.mcap).",
                                                show_default=False)],
    fmt: Annotated[Format, typer.Option("--format", "-f", help="How to show the table.")]
    = Format.table,
    out: Annotated[Path | None, typer.Option(
        "-o", "--out", help="Write to this file (needed for parquet).")] = None,
    at_turn: Annotated[int | None, typer.Option(
        "--at-turn", help="outcomes: the probabilities after this turn, not at the end.")]
    = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing OUT.")]
    = False,
    lenient: LenientOpt = False,
) -> None:
    """Tables of many recordings (the paper's Tables I-II, Figs. 3 and 8-10), by participant.

    Example: [bold]dalog table outcomes recordings/*.mcap --at-turn 68 --format markdown[/bold]

    utterances: turns, Yes/No-utterances per particle (Table I), duration group.
    outcomes: key action probabilities at the end or after --at-turn (Table II).
    curves: every action's probability by turn (Figs. 8-10).
    tightening: + then - for the same situation and the same robot response.
    stages: change points of the No-ratio per particle (Fig. 3).
    """
    from dalog.analysis import to_markdown
    from dalog.terminal import TerminalConsole, terminal_text

    _check_out(out, fmt, force, files)
    tabs = read_tables(files)
    df = compute(what, tabs, at_turn)
    if fmt is Format.table:
        console = TerminalConsole()
        for renderable in _rich_tables(what, df, tabs, at_turn):
            console.print(renderable)
        return
    if fmt is Format.parquet:
        assert out is not None
        df.write_parquet(out)
        return
    text = to_markdown(df) if fmt is Format.markdown else df.write_csv()
    if out is None:
        typer.echo(terminal_text(text), nl=False)
    else:
        out.write_text(text)
