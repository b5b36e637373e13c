"""The tidy Q table every probability analysis reads: ``q_values``, or derived from the
snapshots' ``states`` lists (``q_snapshot``) when only those are given."""

from __future__ import annotations

from typing import Final

import polars as pl

from dalog.analysis._base import FLOAT, INT, STR, Tables, _frame, _session_cols, kept

TIDY_Q: Final[dict[str, pl.DataType]] = _session_cols(
    {"seq": INT, "turn": INT, "block": STR, "state": STR, "action": STR, "q": FLOAT,
     "p": FLOAT})


def _q_values(tables: Tables) -> pl.LazyFrame:
    """The tidy Q table (one row per snapshot, state and action), undone rewards' left
    out: ``q_values``, else exploded from ``q_snapshot``'s ``states``."""
    snap = tables.get("q_snapshot")
    if "q_values" in tables or snap is None:
        return _frame(tables, "q_values", TIDY_Q)
    lf = snap.lazy()
    if "states" not in lf.collect_schema().names():
        return pl.LazyFrame(schema=TIDY_Q)
    rows = (kept(tables, "q_snapshot", lf).select(*_session_cols(), "seq", "turn", "block",
                                                  "states")
            .explode("states").drop_nulls("states").unnest("states"))
    return rows.select([pl.col(c).cast(dt) for c, dt in TIDY_Q.items()])
