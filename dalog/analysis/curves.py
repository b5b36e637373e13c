"""Learning curves (Figs. 8-10) and turns to criterion, from the Q tables."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Final

import numpy as np
import polars as pl

from dalog.analysis._base import (
    DEFAULT_THRESHOLD,
    FLOAT,
    INT,
    STR,
    Tables,
    _sort_states,
    _splits,
    particles_of,
)
from dalog.analysis.qtables import _WIDE_KEYS, _q_values, _state_action, _wide

CORRECT_RESPONSES: Final[Mapping[str, Mapping[str, Mapping[str, str]]]] = {
    "stepwise": {
        "motion": {"yo": "nod", "ne": "nod", "ka": "nod", "yo_yes": "nod", "ne_yes": "nod",
                   "ka_yes": "nod", "yo_no": "shake", "ne_no": "shake", "ka_no": "shake"},
        "speech": {"ne": "nee", "ne_yes": "nee", "*": "none"},
    },
    "switching": {
        "process": {"yo": "memorize", "ne": "recall", "ka": "recall"},
        "speech": {"ne": "nee", "*": "none"},
    },
}




CURVE_SCHEMA: Final[dict[str, pl.DataType]] = {
    "file": STR, "participant": STR, "learner": STR, "block": STR, "state": STR,
    "action": STR, "turn": INT, "p": FLOAT, "q": FLOAT,
}


def _curves_lazy(tables: Tables, blocks: Sequence[str] | None) -> pl.LazyFrame:
    q = _q_values(tables).select(list(CURVE_SCHEMA))
    if blocks is not None:
        q = q.filter(pl.col("block").is_in(list(blocks)))
    splits = _splits(tables).collect()
    if splits.is_empty():
        return q
    # Only rows of a state that split somewhere need the join (speed: most rows do not).
    parents = splits["state"].unique().to_list()
    maybe = (q.filter(pl.col("state").is_in(parents))
             .join(splits.lazy(), on=["file", "block", "state"], how="left",
                   maintain_order="left")
             .filter(pl.col("split_turn").is_null() | (pl.col("turn") <= pl.col("split_turn")))
             .drop("split_turn"))
    return pl.concat([q.filter(~pl.col("state").is_in(parents)), maybe])


def curves(tables: Tables, *, blocks: Sequence[str] | None = None) -> pl.DataFrame:
    """Learning curves: probability (and Q) of every action of every state by turn.

    One row per session, block, state, action and rewarded turn (``p`` after that
    turn's update), from ``q_values``. A split parent's curve ends at its split turn; its
    children start there. ``blocks`` limits the blocks (default all). The rows of one
    curve keep the input's order (an export's: turn order); curves come in no particular
    order (sorting millions of rows by strings would cost more than everything else).
    """
    return _curves_lazy(tables, blocks).collect()


CRITERION_SCHEMA: Final[dict[str, pl.DataType]] = {
    "file": STR, "participant": STR, "learner": STR, "block": STR, "state": STR,
    "action": STR, "first_turn": INT, "last_turn": INT, "final_p": FLOAT,
    "criterion_turn": INT,
}


def turns_to_criterion(tables: Tables, *, threshold: float = DEFAULT_THRESHOLD,
                       correct: Mapping[str, Mapping[str, Mapping[str, str]]]
                       = CORRECT_RESPONSES) -> pl.DataFrame:
    """Turn at which each state's correct response reached criterion, per session.

    The criterion: the probability of the correct action (``correct``: learner -> block
    -> state -> action, ``"*"`` a block's default) is above ``threshold`` at that turn and
    at every later turn of the state's curve (to the end, or to its split). One row per
    session, block and state that has a correct response; ``criterion_turn`` is null
    when it was not reached. ``first_turn``/``last_turn`` bound the state's curve.
    """
    wide, pcols = _wide(tables)
    splits = _splits(tables).collect()
    needed: dict[tuple[str, str], dict[str, str]] = {}  # (learner, block) -> column -> state
    for lrn, blocks in correct.items():
        for block, states in blocks.items():
            cols = {}
            for c in pcols:
                state, action = _state_action(c)
                if states.get(state, states.get("*")) == action:
                    cols[c] = state
            needed[(lrn, block)] = cols
    jobs = [(lrn, block, cols) for (lrn, block), cols in needed.items() if cols]
    frames = pl.collect_all([
        wide.filter((pl.col("learner") == lrn) & (pl.col("block") == block))
        .select(*_WIDE_KEYS, *cols) for lrn, block, cols in jobs])
    parts = [_criterion_block(rows, cols, splits.filter(pl.col("block") == block), threshold)
             for (_, block, cols), rows in zip(jobs, frames, strict=True) if rows.height]
    out = (pl.concat(parts) if parts else pl.DataFrame(schema=CRITERION_SCHEMA))
    return _sort_states(out, particles_of(tables), "block", "_s")


def _criterion_block(rows: pl.DataFrame, cols: Mapping[str, str], splits: pl.DataFrame,
                     threshold: float) -> pl.DataFrame:
    """:func:`turns_to_criterion` of one (learner, block): numpy over the wide snapshots."""
    names = list(cols)
    fcode = rows["file"].cast(pl.Categorical).to_physical().to_numpy()
    order = np.lexsort((rows["seq"].to_numpy(), fcode))
    fcode = fcode[order]
    t = rows["turn"].to_numpy()[order]
    # (columns x snapshots), C-contiguous: every reduction runs along contiguous memory.
    p = np.ascontiguousarray(rows.select(names).to_numpy().astype(np.float64).T[:, order])
    k, n = p.shape
    starts = np.flatnonzero(np.r_[True, fcode[1:] != fcode[:-1]])
    sizes = np.diff(np.r_[starts, n])
    keys = rows.select("file", "participant", "learner", "block")[order[starts]]
    if not splits.is_empty():  # a frozen parent's curve ends at its split turn
        group_of = {f: g for g, f in enumerate(keys["file"].to_list())}
        col_of: dict[str, list[int]] = {}
        for j, c in enumerate(names):
            col_of.setdefault(cols[c], []).append(j)
        split_at = np.full((k, len(starts)), np.iinfo(np.int64).max)
        g_of = np.array([group_of.get(f, -1) for f in splits["file"].to_list()], dtype=np.int64)
        s_state = splits["state"].to_numpy()
        s_turn = splits["split_turn"].to_numpy()
        for state, js in col_of.items():
            m = (s_state == state) & (g_of >= 0)
            for j in js:
                split_at[j, g_of[m]] = s_turn[m]
        p[t[None, :] > np.repeat(split_at, sizes, axis=1)] = np.nan
    valid = ~np.isnan(p)
    big = np.iinfo(np.int64).max
    tt = t[None, :]
    first = np.minimum.reduceat(np.where(valid, tt, big), starts, axis=1).T
    last = np.maximum.reduceat(np.where(valid, tt, -1), starts, axis=1).T
    last_row = np.maximum.reduceat(np.where(valid, np.arange(n)[None, :], -1), starts,
                                   axis=1)
    final = p[np.arange(k)[:, None], np.maximum(last_row, 0)].T
    last_bad = np.maximum.reduceat(np.where(valid & (p <= threshold), tt, -1), starts,
                                   axis=1)
    after = valid & (tt > np.repeat(last_bad, sizes, axis=1))
    crit = np.minimum.reduceat(np.where(after, tt, big), starts, axis=1).T
    gi, ci = np.nonzero(last >= 0)
    states = [_state_action(c) for c in names]
    return keys[gi].with_columns(
        pl.Series("state", [states[x][0] for x in ci], dtype=STR),
        pl.Series("action", [states[x][1] for x in ci], dtype=STR),
        pl.Series("first_turn", first[gi, ci], dtype=INT),
        pl.Series("last_turn", last[gi, ci], dtype=INT),
        pl.Series("final_p", final[gi, ci], dtype=FLOAT),
        pl.Series("criterion_turn", np.where(crit[gi, ci] == big, 0, crit[gi, ci]),
                  dtype=INT),
        pl.Series("_reached", crit[gi, ci] != big),
    ).with_columns(
        pl.when(pl.col("_reached")).then(pl.col("criterion_turn")).alias("criterion_turn")
    ).select(list(CRITERION_SCHEMA))


