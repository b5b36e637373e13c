"""Table I (utterances per particle and label), durations and Table II (key action
probabilities), per session."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Final

import polars as pl

from dalog.analysis._base import (
    DEFAULT_LONG_FROM,
    DEFAULT_SHORT_BELOW,
    FLOAT,
    INT,
    SESSION_KEYS,
    STR,
    Tables,
    answered,
    collect,
    particles_of,
    session_order,
    sessions,
    sort_states,
    split_rows,
    state_sort_key,
)
from dalog.analysis._qtables import q_values_lazy
from dalog.analysis.turns import turns_of

KEY_ACTIONS: Final[Mapping[str, tuple[tuple[str, str | None, str], ...]]] = {
    "switching": (("process", "yo", "memorize"), ("speech", "yo", "none"),
                  ("process", "ne", "recall"), ("speech", "ne", "nee"),
                  ("process", "ka", "recall"), ("speech", "ka", "none")),
    "stepwise": (("motion", None, "nod"), ("motion", None, "shake"),
                 ("motion", None, "none"), ("speech", None, "nee")),
}


def utterance_table(tables: Tables, *, particles: Sequence[str] | None = None
                    ) -> pl.DataFrame:
    """Table I: per session, answered ``turns`` and ``<particle>_yes``/``_no`` counts.

    Every session appears (zeros when it has no answered turn); sorted by participant.
    """
    ps = list(particles) if particles is not None else particles_of(tables)
    names = [f"{p}_{lab}" for p in ps for lab in ("yes", "no")]
    counts = collect(turns_of(tables)
              .group_by("file")
              .agg(pl.len().cast(INT).alias("turns"),
                   *[((pl.col("particle") == p) & (pl.col("label") == lab)).sum()
                     .cast(INT).alias(f"{p}_{lab}")
                     for p in ps for lab in ("yes", "no")]))
    out = (sessions(tables).join(counts, on="file", how="left")
           .with_columns(pl.col("turns", *names).fill_null(0)))
    return session_order(out)


def utterance_table_of_ranges(ranges: Iterable[Tables]) -> pl.DataFrame:
    """:func:`utterance_table` of one session given a turn range at a time (in turn order,
    :func:`dalog.analysis.batches.across_ranges`; each with the same ``"_particles"``):
    the counts of its ranges summed."""
    parts = [utterance_table(r) for r in ranges]
    if not parts:
        raise ValueError("no turn ranges")
    counts = [c for c in parts[0].columns if c not in SESSION_KEYS]
    summed = (pl.concat(parts, how="diagonal").group_by(SESSION_KEYS, maintain_order=True)
              .agg(pl.col(counts).fill_null(0).sum().cast(INT)))
    return session_order(summed)


#: The paper's duration groups: (short below, long from) per experiment (Experiment 1:
#: short below 55, long above 99, Sec. II-C; Experiment 2: short < 22, middle 32-68,
#: long 94-105, Sec. III-D, separated by 30 and 90).
EXPERIMENT_BOUNDS: Final[Mapping[int, tuple[int, int]]] = {1: (55, 100), 2: (30, 90)}


def durations(tables: Tables, *, short_below: int = DEFAULT_SHORT_BELOW,
              long_from: int = DEFAULT_LONG_FROM,
              bounds: Mapping[str, tuple[int, int]] | None = None) -> pl.DataFrame:
    """Duration group of every session: ``turns`` (answered) and ``group``.

    ``short``: turns < ``short_below``; ``long``: turns >= ``long_from``; else ``middle``.
    ``bounds`` gives some files their own (short_below, long_from): a session of the
    paper's Experiment 1 is grouped by Experiment 1's bounds (:data:`EXPERIMENT_BOUNDS`).
    """
    own = pl.LazyFrame([(f, s, lo) for f, (s, lo) in (bounds or {}).items()],
                       schema={"file": STR, "_short": INT, "_long": INT}, orient="row")
    out = (sessions(tables).lazy().join(answered(tables), on="file", how="left")
           .join(own, on="file", how="left")
           .with_columns(pl.col("turns").fill_null(0),
                         pl.col("_short").fill_null(short_below),
                         pl.col("_long").fill_null(long_from))
           .with_columns(group=pl.when(pl.col("turns") < pl.col("_short"))
                         .then(pl.lit("short"))
                         .when(pl.col("turns") >= pl.col("_long")).then(pl.lit("long"))
                         .otherwise(pl.lit("middle")))
           .drop("_short", "_long"))
    return session_order(collect(out))


def _key_frame(key_actions: Mapping[str, Sequence[tuple[str, str | None, str]]]
               ) -> pl.LazyFrame:
    rows = [(lrn, b, s, a, i) for lrn, spec in key_actions.items()
            for i, (b, s, a) in enumerate(spec)]
    return pl.LazyFrame(rows, schema={"learner": STR, "block": STR, "key_state": STR,
                                      "action": STR, "key_order": INT}, orient="row")


OUTCOME_SCHEMA: Final[dict[str, pl.DataType]] = {
    "file": STR, "participant": STR, "learner": STR, "turns": INT, "at_turn": INT,
    "block": STR, "state": STR, "action": STR, "p": FLOAT,
}


def outcomes(tables: Tables, *, at_turn: int | None = None,
             key_actions: Mapping[str, Sequence[tuple[str, str | None, str]]] = KEY_ACTIONS
             ) -> pl.DataFrame:
    """Selection probabilities of each learner's key actions at the end (or ``at_turn``).

    Tidy: one row per session, block, state and key action, from each block's last
    snapshot at a turn <= ``at_turn`` (``at_turn`` is that snapshot's turn; ``turns`` the
    session's answered turns). States frozen by a split are left out.
    """
    keys = _key_frame(key_actions)
    q = q_values_lazy(tables, at_turn=at_turn, last=True).select(
        *SESSION_KEYS, "seq", "turn", "block", "state", "action", "p")
    keyed = (q.join(keys, on=["learner", "block", "action"], how="inner")
             .filter(pl.col("key_state").is_null() | (pl.col("key_state") == pl.col("state")))
             .join(split_rows(tables), on=["file", "block", "state"], how="left")
             .filter(pl.col("split_turn").is_null() | (pl.col("split_turn") > pl.col("turn"))))
    out = collect(keyed.join(answered(tables), on="file", how="left")
                  .with_columns(pl.col("turns").fill_null(0), at_turn=pl.col("turn"))
                  .select(*OUTCOME_SCHEMA, "key_order"))
    return sort_states(out, particles_of(tables), "_s", "key_order").drop("key_order")


def _column_names(key_actions: Mapping[str, Sequence[tuple[str, str | None, str]]]
                  ) -> dict[tuple[str, str, str], bool]:
    """(learner, block, action) -> whether its wide column needs the block in its name."""
    out: dict[tuple[str, str, str], bool] = {}
    for lrn, spec in key_actions.items():
        for b, s, a in spec:
            clash = any(b2 != b and a2 == a and (s is None or s2 is None or s2 == s)
                        for b2, s2, a2 in spec)
            out[(lrn, b, a)] = clash
    return out


def outcome_table(tables: Tables, *, at_turn: int | None = None,
                  key_actions: Mapping[str, Sequence[tuple[str, str | None, str]]]
                  = KEY_ACTIONS, by_state: bool = False) -> pl.DataFrame:
    """Table II: one row per session, one column per key (state, action) probability.

    Columns are ``<state>.<action>`` (``<state>.<block>.<action>`` where the same action
    of two blocks could meet in one state), in particle order (parents before their
    ``_yes``/``_no``) and key-action order; ``at_turn`` is the latest snapshot turn used.
    Sessions without snapshots have nulls. ``by_state``: one row per session and state
    instead, one column per key action (``<action>``, or ``<block>.<action>``), which
    stays narrow for the stepwise learner's many split states.
    """
    long = outcomes(tables, at_turn=at_turn, key_actions=key_actions)
    base = sessions(tables).join(durations(tables).select("file", "turns"), on="file",
                                 how="left")
    return pivot_outcomes(long, base, particles_of(tables), key_actions=key_actions,
                          by_state=by_state)


def pivot_outcomes(long: pl.DataFrame, base: pl.DataFrame, ps: Sequence[str], *,
                   key_actions: Mapping[str, Sequence[tuple[str, str | None, str]]]
                   = KEY_ACTIONS, by_state: bool = False) -> pl.DataFrame:
    """:func:`outcome_table` of :func:`outcomes` ``long``, for the sessions of ``base``
    (``file``, ``participant``, ``learner``, ``turns``) and the particles ``ps``."""
    needs_block = _column_names(key_actions)
    names: list[tuple[str, str, str, str, str]] = []
    sort_key: dict[str, tuple[int, ...]] = {}
    for lrn, b, st, a in long.select("learner", "block", "state", "action").unique(
            maintain_order=True).iter_rows():
        spec = key_actions.get(lrn, ())
        k = next((i for i, (b2, s2, a2) in enumerate(spec)
                  if b2 == b and a2 == a and s2 in (None, st)), len(spec))
        action = f"{b}.{a}" if needs_block.get((lrn, b, a), False) else a
        col = action if by_state else f"{st}.{action}"
        names.append((lrn, b, st, a, col))
        key = (k,) if by_state else (*state_sort_key(st, ps)[:2], k)
        sort_key[col] = min(sort_key.get(col, key), key)
    order = sorted(sort_key, key=lambda c: (sort_key[c], c))
    if long.is_empty():
        empty = base.with_columns(at_turn=pl.lit(None, dtype=INT))
        if by_state:
            empty = empty.with_columns(state=pl.lit(None, dtype=STR))
        return session_order(empty)
    name_frame = pl.DataFrame(names, schema={"learner": STR, "block": STR, "state": STR,
                                             "action": STR, "column": STR}, orient="row")
    long = long.join(name_frame, on=["learner", "block", "state", "action"], how="left")
    at = long.group_by("file").agg(pl.col("at_turn").max())
    if not by_state:
        wide = long.pivot(on="column", index="file", values="p")
        out = (base.join(at, on="file", how="left").join(wide, on="file", how="left")
               .select(*SESSION_KEYS, "turns", "at_turn", *order))
        return session_order(out)
    wide = long.pivot(on="column", index=["file", "state"], values="p")
    out = (base.join(at, on="file", how="left").join(wide, on="file", how="left")
           .select(*SESSION_KEYS, "turns", "at_turn", "state", *order))
    return sort_states(out.filter(pl.col("state").is_not_null()), ps, "_s").vstack(
        out.filter(pl.col("state").is_null()))


