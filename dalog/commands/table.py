"""``dalog table``: the paper's tables of many recordings (Table I, Table II, curves, ...).

Over a dataset (``--from DIR``, :mod:`dalog.dataset`) the table is a polars lazy query
over its parquet files; over recordings, they are first read (on every core, only the
messages the table needs) into a scratch dataset in a temporary folder, and then the same
query runs. Memory is bounded by the query, not by the number of sessions. Shown as a
rich table (default, one per learner for ``outcomes``) or written as markdown, csv or
parquet; rows are sorted by participant, then file.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from dalog.commands._common import JobsOpt, QuietOpt
from dalog.errors import OutputExistsError, ParameterError

if TYPE_CHECKING:
    import polars as pl

    from dalog.analysis import Tables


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


#: The tables each analysis reads (the rest of a recording is not decoded).
_TURN_TABLES = ("sessions", "session_start", "perception", "utterance", "correction",
                "decision", "reward", "undo")
NEEDS: dict[What, tuple[str, ...]] = {
    What.utterances: _TURN_TABLES,
    What.outcomes: (*_TURN_TABLES, "q_snapshot", "state_split"),
    What.curves: ("sessions", "session_start", "utterance", "reward", "undo", "q_snapshot",
                  "state_split"),
    What.tightening: _TURN_TABLES,
    What.stages: _TURN_TABLES,
}


@contextmanager
def open_tables(what: What, files: Sequence[Path], source: Path | None, *,
                jobs: int | None = None, quiet: bool = False) -> Iterator[Tables]:
    """The lazy tables ``what`` needs: of the dataset ``source``, or of ``files`` (read
    into a scratch dataset that lives as long as the context)."""
    import tempfile

    from dalog import dataset as ds
    from dalog.progress import describe_files, progress
    from dalog.tasks import executor_for

    if source is not None:
        if files:
            raise ParameterError("give recordings or --from DATASET, not both")
        yield ds.open_dataset(source).tables()
        return
    if not files:
        raise ParameterError("no recordings: give .mcap files or --from DATASET")
    keys = ds.keys_of(files)  # checks files given twice before any work
    with tempfile.TemporaryDirectory(prefix="dalog-table-") as tmp:
        sources = [ds.source_of(f, k, hashed=False) for f, k in zip(files, keys, strict=True)]
        work = ds.chunks(sources, NEEDS[what])
        with executor_for(len(work), jobs) as ex, progress(
                len(files), f"reading {describe_files(files)}", quiet=quiet) as advance:
            ds.write_parts(Path(tmp) / "parts" / "000001", work, ex, advance)
        yield ds.Dataset(Path(tmp)).tables()


def compute(what: What, tabs: Mapping[str, pl.DataFrame | pl.LazyFrame],
            at_turn: int | None = None) -> pl.DataFrame:
    """The table ``what`` of the recordings' tables, sorted by participant."""
    from dalog import analysis as an

    _check_at_turn(what, at_turn)
    if what is What.utterances:
        groups = an.durations(tabs).select("file", "group")
        return an.utterance_table(tabs).join(groups, on="file", how="left")
    if what is What.outcomes:
        return an.outcome_table(tabs, at_turn=at_turn)
    if what is What.curves:
        return an.curves(tabs).sort("participant", "file", "block", "state", "action",
                                    "turn")
    if what is What.tightening:
        return an.tightening(tabs)
    return an.stages(tabs)


def _check_at_turn(what: What, at_turn: int | None) -> None:
    if at_turn is not None and what is not What.outcomes:
        raise ParameterError(f"--at-turn applies to 'outcomes' only, not to '{what.value}'")
    if at_turn is not None and at_turn < 0:
        raise ParameterError(f"--at-turn = {at_turn} is out of range: allowed turns >= 0")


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


def _rich_tables(what: What, df: pl.DataFrame, tabs: Tables | None = None,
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
    files: Annotated[list[Path] | None, typer.Argument(
        help="Recordings (.mcap); or give --from DATASET.", show_default=False)] = None,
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
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing OUT.")]
    = False,
    jobs: JobsOpt = None,
    quiet: QuietOpt = False,
) -> None:
    """Tables of many recordings (the paper's Tables I-II, Figs. 3 and 8-10), by participant.

    Example: [bold]dalog table outcomes recordings/*.mcap --at-turn 68 --format markdown[/bold]

    Over a dataset: [bold]dalog table utterances --from sessions.dataset[/bold]

    utterances: turns, Yes/No-utterances per particle (Table I), duration group.
    outcomes: key action probabilities at the end or after --at-turn (Table II).
    curves: every action's probability by turn (Figs. 8-10).
    tightening: + then - for the same situation and the same robot response.
    stages: change points of the No-ratio per particle (Fig. 3).
    """
    from rich.console import Console

    from dalog.analysis import to_markdown

    inputs = list(files or [])
    _check_at_turn(what, at_turn)
    _check_out(out, fmt, force, inputs)
    with open_tables(what, inputs, source, jobs=jobs, quiet=quiet) as tabs:
        df = compute(what, tabs, at_turn)
        if fmt is Format.table:
            console = Console()
            for renderable in _rich_tables(what, df, tabs, at_turn):
                console.print(renderable)
            return
    if fmt is Format.parquet:
        assert out is not None
        df.write_parquet(out)
        return
    text = to_markdown(df) if fmt is Format.markdown else df.write_csv()
    if out is None:
        typer.echo(text, nl=False)
    else:
        out.write_text(text)
