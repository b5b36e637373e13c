"""The tidy Q table every probability analysis reads: ``q_values``, or derived from the
snapshots' ``states`` lists (``q_snapshot``) when only those are given."""

from __future__ import annotations

from typing import Final

import polars as pl

from dalog.analysis._base import (
    FLOAT,
    INT,
    STR,
    Tables,
    collect,
    frame_of,
    kept,
    session_cols,
)

TIDY_Q: Final[dict[str, pl.DataType]] = session_cols(
    {"seq": INT, "turn": INT, "block": STR, "state": STR, "action": STR, "q": FLOAT,
     "p": FLOAT})


def _last(lf: pl.LazyFrame, at_turn: int | None, last: bool) -> pl.LazyFrame:
    if at_turn is not None:
        lf = lf.filter(pl.col("turn") <= at_turn)
    if last:  # each block's last snapshot of each session (the keys first: a small frame)
        keys = collect(lf.group_by("file", "block").agg(pl.col("seq").max()))
        # the seqs first (a filter on one column, pushed into the scan: the states of
        # every other snapshot are never decoded), then exactly the keys
        seqs = keys.get_column("seq").unique().sort().implode()
        lf = (lf.filter(pl.col("seq").is_in(seqs))
              .join(keys.lazy(), on=["file", "block", "seq"], how="semi"))
    return lf


def q_values_lazy(tables: Tables, *, at_turn: int | None = None, last: bool = False,
              snapshots: pl.Expr | None = None) -> pl.LazyFrame:
    """The tidy Q table (one row per snapshot, state and action), undone rewards' left
    out: exploded from ``q_snapshot``'s ``states``, else ``q_values`` (the same rows).
    Only snapshots at turns <= ``at_turn``, only each block's ``last`` one per session,
    only those where ``snapshots`` (of learner, block, ...) holds, if asked: chosen
    before the snapshots are exploded (so a query of a session's last snapshots decodes
    only theirs: from ``q_values``, which a dataset derives by exploding every snapshot,
    it decoded all of them, 15 s and +100 MB at 10^6 turns)."""
    snap = tables.get("q_snapshot")
    if snap is None or "states" not in snap.lazy().collect_schema().names():
        if "q_values" not in tables:
            return pl.LazyFrame(schema=TIDY_Q)
        lf = frame_of(tables, "q_values", TIDY_Q)
        return _last(lf if snapshots is None else lf.filter(snapshots), at_turn, last)
    lf = snap.lazy()
    lf = kept(tables, "q_snapshot", lf).select(*session_cols(), "seq", "turn", "block",
                                               "states")
    if snapshots is not None:
        lf = lf.filter(snapshots)
    rows = _last(lf, at_turn, last).explode("states").drop_nulls("states").unnest("states")
    return rows.select([pl.col(c).cast(dt) for c, dt in TIDY_Q.items()])
