"""The per-turn table every other analysis starts from (answered turns, corrected
inputs, the judged decision)."""

from __future__ import annotations

from typing import Final

import polars as pl

from dalog.analysis._base import (
    BOOL,
    INT,
    STR,
    Frame,
    Tables,
    frame_of,
    particles_of,
    session_cols,
    sessions,
)

TURN_SCHEMA: Final[dict[str, pl.DataType]] = {
    "file": STR, "participant": STR, "learner": STR, "turn": INT, "object": STR,
    "word": STR, "particle": STR, "label": STR, "motion": STR, "speech": STR,
    "belief": STR, "reward": INT, "corrected": BOOL,
}

#: Table II's actions: learner -> (block, state or None for every state, action).

# --------------------------------------------------------------------------- turns


def turns(tables: Tables) -> pl.DataFrame:
    """One row per answered turn per session (module docstring), by participant, file, turn.

    Columns: file, participant, learner, turn, object, word, particle, label, motion,
    speech, belief, reward (+1/-1), corrected (the turn had an operator correction).
    A ``"turns"`` entry in ``tables`` (see :func:`with_turns`) is returned as is.
    """
    if "turns" in tables:
        return tables["turns"].lazy().collect()
    return _turns_lazy(tables).collect()


def with_turns(tables: Tables) -> dict[str, Frame]:
    """``tables`` plus what every analysis needs, computed once for reuse: :func:`turns`
    under ``"turns"``, :func:`sessions` under ``"_sessions"`` and :func:`particles_of`
    under ``"_particles"``. Every function of this module accepts the result."""
    out = dict(tables)
    out["turns"] = turns(tables)
    out["_sessions"] = sessions(tables)
    out["_particles"] = pl.DataFrame({"particle": particles_of(tables)}, schema={
        "particle": STR})
    return out


def latest_of(col: str) -> pl.Expr:
    """In a group: ``col`` of the row with the largest ``seq`` among those that set it."""
    return pl.col(col).get(pl.when(pl.col(col).is_not_null()).then(pl.col("seq")).arg_max())


def _turns_lazy(tables: Tables) -> pl.LazyFrame:
    key = ["file", "turn"]
    # The turn protocol (dalog.world.protocol) allows one perception, one utterance and one
    # reward per turn, so those join as they are; only decisions (one per correction)
    # and corrections need their latest per turn.
    rewards = (frame_of(tables, "reward", session_cols({"seq": INT, "judged_turn": INT,
                                                       "value": INT}))
               .select("file", pl.col("judged_turn").alias("turn"), "participant", "learner",
                       pl.col("value").alias("reward")))
    cols = {"file": STR, "turn": INT, "seq": INT, "object": STR, "word": STR,
            "particle": STR, "label": STR}
    perception = frame_of(tables, "perception", cols).select(*key, "object")
    utterance = (frame_of(tables, "utterance", cols)
                 .select(*key, "word", "particle", "label", pl.col("seq").alias("_useq")))
    correction = (frame_of(tables, "correction", cols).group_by(key)
                  .agg(*[latest_of(c).alias(f"_c{c}") for c in ("object", "word", "particle",
                                                             "label")],
                       pl.col("seq").filter(pl.col("label").is_not_null()).max()
                       .alias("_clseq"),
                       pl.lit(True).alias("corrected")))
    decisions = (frame_of(tables, "decision", {"file": STR, "turn": INT, "seq": INT,
                                             "motion": STR, "speech": STR, "belief": STR})
                 .sort("seq").unique(subset=key, keep="last")
                 .select(*key, "motion", "speech", "belief"))
    later_label = pl.col("_clabel").is_not_null() & (
        pl.col("_useq").is_null() | (pl.col("_clseq") > pl.col("_useq")))
    return (rewards
            .join(perception, on=key, how="left")
            .join(utterance, on=key, how="left")
            .join(correction, on=key, how="left")
            .join(decisions, on=key, how="left")
            .with_columns(pl.coalesce("_cobject", "object").alias("object"),
                          pl.coalesce("_cword", "word").alias("word"),
                          pl.coalesce("_cparticle", "particle").alias("particle"),
                          pl.when(later_label).then(pl.col("_clabel"))
                          .otherwise(pl.col("label")).alias("label"),
                          pl.col("corrected").fill_null(False))
            .select(list(TURN_SCHEMA))
            .sort("participant", "file", "turn"))


def turns_of(tables: Tables) -> pl.LazyFrame:
    if "turns" in tables:
        return tables["turns"].lazy()
    return _turns_lazy(tables)


