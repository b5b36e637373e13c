"""Fig. 3's Yes-minus-No walk and the tightening of evaluation (Sec. III-C)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Final

import polars as pl

from dalog.analysis._base import (
    INT,
    SESSION_KEYS,
    STR,
    Tables,
    collect,
    particles_of,
    session_order,
)
from dalog.analysis.turns import turns_of

WALK_SCHEMA: Final[dict[str, pl.DataType]] = {
    "file": STR, "participant": STR, "learner": STR, "particle": STR, "turn": INT,
    "n": INT, "label": STR, "reward": INT, "step": INT, "cum": INT,
}


def yes_no_walk(tables: Tables) -> pl.DataFrame:
    """Fig. 3: per session and particle, the cumulative Yes- minus No-utterance count.

    One row per answered turn: ``n`` is the index of the utterance among those with its
    particle, ``step`` +1 (Yes) or -1 (No), ``cum`` the running sum, with the reward.
    """
    ps = particles_of(tables)
    t = (turns_of(tables)
         .filter(pl.col("particle").is_not_null() & pl.col("label").is_not_null())
         .with_columns(_o=pl.col("particle").replace_strict(
             {p: i for i, p in enumerate(ps)}, default=len(ps), return_dtype=INT))
         .sort("participant", "file", "_o", "particle", "turn")
         .with_columns(step=pl.when(pl.col("label") == "yes").then(1).otherwise(-1).cast(INT),
                       _g=((pl.col("file") != pl.col("file").shift())
                           | (pl.col("particle") != pl.col("particle").shift()))
                       .fill_null(True).cum_sum())
         .with_columns(n=pl.int_range(1, pl.len() + 1, dtype=INT).over("_g"),
                       cum=pl.col("step").cum_sum().over("_g"))
         .select(list(WALK_SCHEMA))
         .collect())
    return t



TIGHTENING_SCHEMA: Final[dict[str, pl.DataType]] = {
    "file": STR, "participant": STR, "learner": STR, "label": STR, "particle": STR,
    "motion": STR, "speech": STR, "first_plus_turn": INT, "last_plus_turn": INT,
    "minus_turn": INT, "n_plus": INT, "n_minus": INT,
}


def tightening(tables: Tables, *, min_plus: int = 1, min_minus: int = 1) -> pl.DataFrame:
    """Tightening of evaluation (Sec. III-C): + then - for the same situation and response.

    Situation = (label, particle, motion, speech) within a session. Each run of at least
    ``min_plus`` ``+`` rewards followed directly (within the situation) by a run of at
    least ``min_minus`` ``-`` rewards is one row: first and last ``+`` turn, the first
    ``-`` turn (``minus_turn``) and the runs' lengths.
    """
    return tightening_of_ranges([tables], min_plus=min_plus, min_minus=min_minus)


_SITUATION: Final = ("file", "label", "particle", "motion", "speech")
#: A run: consecutive rewards of one value in one situation (turns start..end, len).
_RUN: Final = ("participant", "learner", *_SITUATION, "reward", "start", "end", "len")


def tightening_of_ranges(ranges: Iterable[Tables], *, min_plus: int = 1, min_minus: int = 1
                         ) -> pl.DataFrame:
    """:func:`tightening` of sessions given a turn range at a time, in turn order
    (:func:`dalog.analysis.batches.across_ranges`): each range's turns make runs that
    continue the last two runs of each situation carried from the ranges before (a pair
    of runs is final once a third run of its situation follows, or at the end)."""
    carry = pl.DataFrame(schema={c: TIGHTENING_SCHEMA.get(c, INT) for c in _RUN})
    pairs: list[pl.DataFrame] = []
    for tables in ranges:
        turns = (turns_of(tables)
                 .drop_nulls(["label", "particle", "motion", "speech", "reward"])
                 .select("participant", "learner", *_SITUATION, "reward",
                         pl.col("turn").alias("start"), pl.col("turn").alias("end"),
                         pl.lit(1, dtype=INT).alias("len")))
        runs = _merged(pl.concat([carry.lazy(), turns], how="vertical_relaxed"))
        pairs.append(_pairs(runs, min_plus, min_minus, final=False))
        carry = runs.filter((pl.col("_sit").shift(-2) != pl.col("_sit"))
                            .fill_null(True)).select(_RUN)
    pairs.append(_pairs(_merged(carry.lazy()), min_plus, min_minus, final=True))
    out = pl.concat(pairs).select([pl.col(c).cast(dt) for c, dt in TIGHTENING_SCHEMA.items()])
    return session_order(out, "minus_turn", "particle", "label")


def _merged(runs: pl.LazyFrame) -> pl.DataFrame:
    """``runs`` in situation and turn order with each run of one reward in one situation
    made one (``_sit`` numbers the situations)."""
    def new(cols: Sequence[str]) -> pl.Expr:
        return pl.any_horizontal([pl.col(c) != pl.col(c).shift() for c in cols]
                                 ).fill_null(True)

    new_sit = new(_SITUATION)
    return collect(runs.sort(*_SITUATION, "start")
                   .with_columns(_sit=new_sit.cum_sum(),
                                 _run=(new_sit | new(["reward"])).cum_sum())
                   .group_by("_run")
                   .agg(pl.col("_sit", "participant", "learner", *_SITUATION, "reward")
                        .first(), pl.col("start").min(), pl.col("end").max(),
                        pl.col("len").sum())
                   .sort("_run").drop("_run"))


def _pairs(runs: pl.DataFrame, min_plus: int, min_minus: int, *, final: bool
           ) -> pl.DataFrame:
    """The rows of ``runs`` (:func:`_merged`) whose + run is followed in its situation by
    a - run, with the lengths asked for; unless ``final``, only those whose - run is
    followed by another run (it cannot grow any more)."""
    settled = pl.lit(True) if final else (pl.col("_sit").shift(-2) == pl.col("_sit"))
    return (runs.with_columns(pl.col("_sit", "reward", "start", "len").shift(-1)
                              .name.prefix("next_"), _settled=settled.fill_null(False))
            .filter(pl.col("_settled") & (pl.col("_sit") == pl.col("next__sit"))
                    & (pl.col("reward") == 1)
                    & (pl.col("next_reward") == -1) & (pl.col("len") >= min_plus)
                    & (pl.col("next_len") >= min_minus))
            .select(*SESSION_KEYS, "label", "particle", "motion", "speech",
                    pl.col("start").alias("first_plus_turn"),
                    pl.col("end").alias("last_plus_turn"),
                    pl.col("next_start").alias("minus_turn"),
                    pl.col("len").alias("n_plus"),
                    pl.col("next_len").alias("n_minus")))
