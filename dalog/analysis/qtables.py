"""The Q tables: the tidy ``q_values`` and the wide ``q_snapshot``, each derived from the
other when only one is given."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Final

import polars as pl

from dalog.analysis._base import FLOAT, INT, STR, Tables, _frame, _session_cols, kept

_TIDY_Q: Final[dict[str, pl.DataType]] = _session_cols(
    {"seq": INT, "turn": INT, "block": STR, "state": STR, "action": STR, "q": FLOAT,
     "p": FLOAT})
_WIDE_KEYS: Final[dict[str, pl.DataType]] = _session_cols(
    {"seq": INT, "turn": INT, "block": STR})


def _p_columns(names: Iterable[str]) -> list[str]:
    return [c for c in names if c.startswith("states.") and c.endswith(".p")
            and c.count(".") == 3]


def _state_action(column: str) -> tuple[str, str]:
    _, state, action, _ = column.split(".")
    return state, action


def _q_values(tables: Tables) -> pl.LazyFrame:
    """The tidy Q table: ``q_values``, else unpivoted from the wide ``q_snapshot``."""
    if "q_values" in tables or "q_snapshot" not in tables:
        return _frame(tables, "q_values", _TIDY_Q)
    snap = kept(tables, "q_snapshot", tables["q_snapshot"].lazy())
    pcols = _p_columns(snap.collect_schema().names())
    keys = list(_WIDE_KEYS)
    if not pcols:
        return pl.LazyFrame(schema=_TIDY_Q)
    p = snap.unpivot(index=keys, on=pcols, variable_name="_c", value_name="p")
    q = snap.unpivot(index=[], on=[c[:-1] + "q" for c in pcols], value_name="q").select("q")
    names = {c: _state_action(c) for c in pcols}
    return (pl.concat([p, q], how="horizontal").drop_nulls("p")
            .with_columns(state=pl.col("_c").replace_strict({c: v[0] for c, v in names.items()},
                                                            return_dtype=STR),
                          action=pl.col("_c").replace_strict({c: v[1] for c, v in names.items()},
                                                             return_dtype=STR))
            .select([pl.col(c).cast(dt) for c, dt in _TIDY_Q.items()]))


def _wide(tables: Tables) -> tuple[pl.LazyFrame, list[str]]:
    """Snapshots, one row per block per reward, with a ``states.<s>.<a>.p`` column per
    (state, action): ``q_snapshot``, else pivoted from ``q_values``."""
    if "q_snapshot" in tables:
        pcols = _p_columns(tables["q_snapshot"].lazy().collect_schema().names())
        return _frame(tables, "q_snapshot", _WIDE_KEYS | dict.fromkeys(pcols, FLOAT)), pcols
    tidy = _q_values(tables).collect()
    if tidy.is_empty():
        return pl.LazyFrame(schema=_WIDE_KEYS), []
    wide = (tidy.with_columns(_c=pl.concat_str(pl.lit("states."), "state", pl.lit("."),
                                               "action", pl.lit(".p")))
            .pivot(on="_c", index=list(_WIDE_KEYS), values="p"))
    return wide.lazy(), _p_columns(wide.columns)


