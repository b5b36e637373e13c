"""Every table at once, markdown rendering and concatenation of analysis frames."""

from __future__ import annotations

from collections.abc import Callable, Iterable

import polars as pl

from dalog.analysis._base import DEFAULT_MIN_SEGMENT, DEFAULT_THRESHOLD, Tables
from dalog.analysis._scaffolding import tightening, yes_no_walk
from dalog.analysis._tables import durations, outcome_table, utterance_table
from dalog.analysis.curves import curves, turns_to_criterion
from dalog.analysis.stages import stages
from dalog.analysis.turns import turns, with_turns


def all_tables(tables: Tables, *, at_turn: int | None = None,
               threshold: float = DEFAULT_THRESHOLD, min_segment: int = DEFAULT_MIN_SEGMENT,
               penalty: float | None = None, threads: int = 4) -> dict[str, pl.DataFrame]:
    """Every analysis table of the sessions, the per-turn table computed once.

    With ``threads > 1`` the tables are computed concurrently (polars and numpy release
    the GIL): curves and criterion, which do not need the per-turn table, start while it
    is computed. ``threads = 1`` computes them one after the other.
    """
    from concurrent.futures import Future, ThreadPoolExecutor

    def later(t: Tables) -> dict[str, Callable[[], pl.DataFrame]]:
        return {
            "outcomes": lambda: outcome_table(t, at_turn=at_turn),
            "stages": lambda: stages(t, min_segment=min_segment, penalty=penalty),
            "tightening": lambda: tightening(t),
            "walk": lambda: yes_no_walk(t),
            "utterances": lambda: utterance_table(t),
            "durations": lambda: durations(t),
        }

    first: dict[str, Callable[[], pl.DataFrame]] = {
        "curves": lambda: curves(tables),
        "criterion": lambda: turns_to_criterion(tables, threshold=threshold),
    }
    if threads <= 1:
        t = with_turns(tables)
        done = {name: job() for name, job in (first | later(t)).items()}
    else:
        with ThreadPoolExecutor(max_workers=threads) as pool:
            futures: dict[str, Future[pl.DataFrame]] = {
                name: pool.submit(job) for name, job in first.items()}
            t = with_turns(tables)
            futures |= {name: pool.submit(job) for name, job in later(t).items()}
            done = {name: f.result() for name, f in futures.items()}
    done["turns"] = turns(t)
    order = ("turns", "utterances", "durations", "outcomes", "curves", "criterion", "walk",
             "stages", "tightening")
    return {name: done[name] for name in order}





def to_markdown(df: pl.DataFrame, *, digits: int = 3) -> str:
    """``df`` as a GitHub markdown table (floats to ``digits`` places, nulls empty)."""

    def cell(v: object) -> str:
        if v is None:
            return ""
        if isinstance(v, float):
            return f"{v:.{digits}f}"
        if isinstance(v, list | tuple):
            return ", ".join(cell(x) for x in v)
        return str(v).replace("|", "\\|")

    lines = ["| " + " | ".join(c.replace("|", "\\|") for c in df.columns) + " |",
             "|" + "|".join("---" for _ in df.columns) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in df.iter_rows()]
    return "\n".join(lines) + "\n"


def concat_frames(frames: Iterable[pl.DataFrame]) -> pl.DataFrame:
    """Concatenate analysis frames of several calls (columns unioned)."""
    return pl.concat(list(frames), how="diagonal_relaxed")
