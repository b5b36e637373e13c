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
    collect,
    particles_of,
    sort_states,
    split_rows,
)
from dalog.analysis._qtables import q_values_lazy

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


def curves_lazy(tables: Tables, blocks: Sequence[str] | None,
                 rows: pl.Expr | None = None, snapshots: pl.Expr | None = None
                 ) -> pl.LazyFrame:
    """The curves' rows (only ``rows`` of ``snapshots``), a split parent's cut at its
    split."""
    if blocks is not None:
        only = pl.col("block").is_in(list(blocks))
        snapshots = only if snapshots is None else snapshots & only
    q = q_values_lazy(tables, snapshots=snapshots).select(list(CURVE_SCHEMA))
    if rows is not None:
        q = q.filter(rows)
    splits = collect(split_rows(tables))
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
    return collect(curves_lazy(tables, blocks))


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
    # The rows of a correct action: per (learner, block), the action's states, or any
    # state but those listed for the block's default action.
    blocks = pl.lit(False)
    is_correct = pl.lit(False)
    for lrn, by_block in correct.items():
        for b, states in by_block.items():
            here = (pl.col("learner") == lrn) & (pl.col("block") == b)
            listed = [st for st in states if st != "*"]
            right = pl.lit(False)
            for a in dict.fromkeys(states.values()):
                mine = [st for st in listed if states[st] == a]
                right |= (pl.col("action") == a) & (
                    pl.col("state").is_in(mine) | (~pl.col("state").is_in(listed)
                                                   if states.get("*") == a else False))
            blocks |= here
            is_correct |= here & right
    # Each curve's turns and probabilities as lists first: the correct ones are chosen
    # and cut at their split as few rows (one per curve), then exploded and aggregated
    # by an integer key (row-level string work once, in the group_by).
    key = ["file", "block", "state", "action"]
    curves_ = (q_values_lazy(tables, snapshots=blocks).group_by(key)
               .agg(pl.col("participant", "learner").first(), "turn", "p")
               .filter(is_correct)
               .join(split_rows(tables), on=["file", "block", "state"], how="left")
               .with_row_index("_c"))
    points = (curves_.select("_c", "split_turn", "turn", "p").explode("turn", "p")
              .filter(pl.col("split_turn").is_null() | (pl.col("turn") <= pl.col("split_turn"))))
    # The criterion turn: the first turn after the last one at or below the threshold.
    last_bad = pl.col("turn").filter(pl.col("p") <= threshold).max().fill_null(-1)
    stats = points.group_by("_c").agg(
        pl.col("turn").min().alias("first_turn"), pl.col("turn").max().alias("last_turn"),
        pl.col("p").get(pl.col("turn").arg_max()).alias("final_p"),
        pl.col("turn").filter(pl.col("turn") > last_bad).min().alias("criterion_turn"))
    out = collect(curves_.select("_c", *SESSION_KEYS, "block", "state", "action")
                  .join(stats, on="_c"))
    return sort_states(out.select([pl.col(c).cast(dt) for c, dt in CRITERION_SCHEMA.items()]),
                        particles_of(tables), "block", "_s")
