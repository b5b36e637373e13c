"""Learning curves (Figs. 8-10) and turns to criterion, from the Q tables."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Final

import polars as pl

from dalog.analysis._base import (
    DEFAULT_THRESHOLD,
    FLOAT,
    INT,
    SESSION_KEYS,
    STR,
    Tables,
    _sort_states,
    _splits,
    collect,
    particles_of,
)
from dalog.analysis.qtables import _q_values

#: The correct response of each state: learner -> block -> state -> action; ``"*"`` is
#: the block's default. Stepwise motion: nod to every unsplit particle and to Yes-states,
#: shake to No-states (the paper states ka_yes/ka_no; yo/ne alike is this table's choice).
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
    splits = collect(_splits(tables))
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
    return collect(_curves_lazy(tables, blocks))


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
    explicit = pl.LazyFrame(
        [(lrn, b, st, a) for lrn, blocks in correct.items() for b, states in blocks.items()
         for st, a in states.items() if st != "*"],
        schema={"learner": STR, "block": STR, "state": STR, "_correct": STR}, orient="row")
    default = pl.LazyFrame(
        [(lrn, b, states["*"]) for lrn, blocks in correct.items()
         for b, states in blocks.items() if "*" in states],
        schema={"learner": STR, "block": STR, "_default": STR}, orient="row")
    blocks = explicit.select("learner", "block").unique()
    rows = (_curves_lazy(tables, None)
            .join(blocks, on=["learner", "block"], how="semi")
            .join(explicit, on=["learner", "block", "state"], how="left")
            .join(default, on=["learner", "block"], how="left")
            .filter(pl.col("action") == pl.coalesce("_correct", "_default")))
    # The criterion turn: the first turn after the last one at or below the threshold.
    last_bad = pl.col("turn").filter(pl.col("p") <= threshold).max().fill_null(-1)
    out = collect(rows.group_by(*SESSION_KEYS, "block", "state", "action").agg(
        pl.col("turn").min().alias("first_turn"), pl.col("turn").max().alias("last_turn"),
        pl.col("p").sort_by("turn").last().alias("final_p"),
        pl.col("turn").filter(pl.col("turn") > last_bad).min().alias("criterion_turn")))
    return _sort_states(out.select([pl.col(c).cast(dt) for c, dt in CRITERION_SCHEMA.items()]),
                        particles_of(tables), "block", "_s")
