"""Fig. 3's Yes-minus-No walk and the tightening of evaluation (Sec. III-C)."""

from __future__ import annotations

from typing import Final

import polars as pl

from dalog.analysis._base import (
    INT,
    SESSION_KEYS,
    STR,
    Tables,
    _session_order,
    particles_of,
)
from dalog.analysis.turns import _turns_of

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
    t = (_turns_of(tables)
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
    situation = ["file", "label", "particle", "motion", "speech"]
    t = (_turns_of(tables)
         .drop_nulls(["label", "particle", "motion", "speech", "reward"])
         .sort(*situation, "turn"))
    # A new run where the situation or the reward changes (rows are sorted by situation).
    new_sit = pl.any_horizontal([pl.col(c) != pl.col(c).shift() for c in situation])
    new_sit = new_sit.fill_null(True)
    runs = (t.with_columns(_sit=new_sit.cum_sum(),
                           _run=(new_sit | (pl.col("reward") != pl.col("reward").shift())
                                 .fill_null(True)).cum_sum())
            .group_by("_run")
            .agg(pl.col("_sit", "participant", "learner", *situation, "reward").first(),
                 pl.col("turn").min().alias("start"), pl.col("turn").max().alias("end"),
                 pl.len().cast(INT).alias("len"))
            .sort("_run")
            .with_columns(pl.col("_sit", "reward", "start", "len").shift(-1)
                          .name.prefix("next_"))
            .filter((pl.col("_sit") == pl.col("next__sit")) & (pl.col("reward") == 1)
                    & (pl.col("next_reward") == -1) & (pl.col("len") >= min_plus)
                    & (pl.col("next_len") >= min_minus))
            .select(*SESSION_KEYS, "label", "particle", "motion", "speech",
                    pl.col("start").alias("first_plus_turn"),
                    pl.col("end").alias("last_plus_turn"),
                    pl.col("next_start").alias("minus_turn"),
                    pl.col("len").alias("n_plus"),
                    pl.col("next_len").alias("n_minus"))
            .select([pl.col(c).cast(dt) for c, dt in TIGHTENING_SCHEMA.items()])
            .collect())
    return _session_order(runs, "minus_turn", "particle", "label")


