"""Analysis of many sessions at once: the paper's tables and figures as tidy polars frames.

Every function takes the per-kind tables of :mod:`dalog.export` (``tables`` /
``concat_tables``, or ``pl.scan_parquet`` of an export: eager or lazy frames) for any
number of sessions, and returns a :class:`polars.DataFrame` keyed by ``file`` (one
recording = one session) with ``participant`` and ``learner``. Pure: no I/O, no clock.

Decisions (written down here, relied on by ``dalog table`` and ``analysis/``):

* **Answered turn**: a turn with a Reward (``judged_turn``). Turns never rewarded are left
  out everywhere; a session without rewards has no rows in per-turn frames and a row of
  zeros (counts) or nulls (probabilities) in per-session frames.
* **Inputs after corrections**: a turn's object is the last one set by its Perception or
  a Correction (by ``seq``); word and particle likewise from the Utterance and
  Corrections; its ``label`` is the last non-null label of the Utterance and the turn's
  Corrections. ``motion``/``speech``/``belief`` are those of the turn's last Decision (the
  one the reward judged); null when the recording has no decisions.
* **Probabilities** come from the QSnapshot tables: :func:`curves` from the tidy
  ``q_values``, :func:`outcomes` and :func:`turns_to_criterion` from the wide
  ``q_snapshot`` (one row per snapshot, a ``states.<s>.<a>.p`` column per state and
  action: many times fewer rows to touch); either table is derived from the other when
  only one is given. A state frozen by a split (its ``StateSplit`` at turn ``t``) is kept
  by the learner in later snapshots; here its curve ends at ``t`` and it is left out of
  outcomes at turns ``>= t``.
* **Order**: per-session frames are sorted by participant, then file; :func:`curves`
  (millions of rows) keeps each curve in the input's order and the curves unsorted.
* Pass :func:`with_turns` of the tables to compute several frames: the per-turn table,
  the sessions and the particles are then computed once.
* **Particles** are the sessions' worlds' (``world.particles`` of the SessionStart), in
  world order, plus any other particle heard; the paper's world when there is neither.
* State keys sort by particle (world order), each parent before its ``_yes``/``_no``.

Scaffolding measures (Sec. II-C, III-C of the paper):

* :func:`yes_no_walk` is Fig. 3: per particle, +1 per Yes- and -1 per No-utterance,
  cumulated at the turn of each utterance with that particle, with the reward.
* :func:`stages` fits a piecewise-constant No-ratio to each (session, particle) sequence
  of No-indicators by **exact optimal partitioning**: dynamic programming minimises
  ``sum over segments of the Bernoulli negative log-likelihood at the segment's MLE +
  penalty * (number of change points)`` over every partition whose segments have at least
  ``min_segment`` utterances (default 5). ``penalty`` defaults to ``1.5 * ln(n)`` (``n``:
  utterances with that particle), BIC-like (BIC's ``ln n`` per change point, for its two
  parameters, location and new rate, times 1.5): on 300 simulated constant sequences of
  20-200 utterances it finds a spurious change in at most ~4 % (against ~15 % at
  ``1.0 * ln n``), and it finds a 0.05 -> 0.5 jump half-way in 100 utterances > 99 % of
  the time. A sequence shorter than ``2 * min_segment`` is one stage. Ties between equal
  costs go to the smallest candidate start (the longer last segment).
* :func:`tightening` (Sec. III-C): within one session and one situation (label, particle,
  robot motion, robot speech), taken in turn order, every run of ``+`` rewards followed
  directly by a run of ``-`` rewards (of at least ``min_plus`` and ``min_minus`` rewards)
  is one tightening, listed with the first and last ``+`` turns and the first ``-`` turn.
* :func:`durations` groups sessions by answered turns: ``short`` below ``short_below``
  (default 30), ``long`` from ``long_from`` (default 90), else ``middle``. The defaults
  separate the paper's Experiment 2 groups (short < 22, middle 32-68, long 94-105); use
  55 / 99 for Experiment 1's two groups.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Final

import numpy as np
import numpy.typing as npt
import polars as pl

Frame = pl.DataFrame | pl.LazyFrame
Tables = Mapping[str, Frame]

STR: Final = pl.String()
INT: Final = pl.Int64()
FLOAT: Final = pl.Float64()
BOOL: Final = pl.Boolean()

SESSION_KEYS: Final = ("file", "participant", "learner")

TURN_SCHEMA: Final[dict[str, pl.DataType]] = {
    "file": STR, "participant": STR, "learner": STR, "turn": INT, "object": STR,
    "word": STR, "particle": STR, "label": STR, "motion": STR, "speech": STR,
    "belief": STR, "reward": INT, "corrected": BOOL,
}

#: Table II's actions: learner -> (block, state or None for every state, action).
KEY_ACTIONS: Final[Mapping[str, tuple[tuple[str, str | None, str], ...]]] = {
    "switching": (("process", "yo", "memorize"), ("speech", "yo", "none"),
                  ("process", "ne", "recall"), ("speech", "ne", "nee"),
                  ("process", "ka", "recall"), ("speech", "ka", "none")),
    "stepwise": (("motion", None, "nod"), ("motion", None, "shake"),
                 ("motion", None, "none"), ("speech", None, "nee")),
}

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

DEFAULT_PARTICLES: Final = ("yo", "ne", "ka")
DEFAULT_THRESHOLD: Final = 0.9
DEFAULT_MIN_SEGMENT: Final = 5
DEFAULT_PENALTY_SCALE: Final = 1.5
DEFAULT_SHORT_BELOW: Final = 30
DEFAULT_LONG_FROM: Final = 90


# --------------------------------------------------------------------------- helpers


def _frame(tables: Tables, kind: str, cols: Mapping[str, pl.DataType]) -> pl.LazyFrame:
    """``tables[kind]`` as a lazy frame with exactly ``cols`` (missing ones null)."""
    t = tables.get(kind)
    if t is None:
        return pl.LazyFrame(schema=dict(cols))
    lf = t.lazy()
    have = set(lf.collect_schema().names())
    return lf.select([pl.col(c).cast(dt) if c in have else pl.lit(None, dtype=dt).alias(c)
                      for c, dt in cols.items()])


def _session_cols(extra: Mapping[str, pl.DataType] | None = None) -> dict[str, pl.DataType]:
    return {"file": STR, "participant": STR, "learner": STR, **(extra or {})}


def sessions(tables: Tables) -> pl.DataFrame:
    """Every session the tables know (``file``, ``participant``, ``learner``), by file."""
    if "_sessions" in tables:
        return tables["_sessions"].lazy().collect()
    kinds = ("session_start", "perception", "utterance", "reward", "session_end")
    parts = [_frame(tables, k, _session_cols()) for k in kinds if k in tables]
    if not parts:
        return pl.DataFrame(schema=_session_cols())
    return (pl.concat(parts).unique(subset="file", keep="first", maintain_order=True)
            .sort("file").collect())


def of_learner(tables: Tables, learner: str) -> dict[str, pl.LazyFrame]:
    """The sessions of one learner only (every table filtered on ``learner``)."""
    return {k: v.lazy().filter(pl.col("learner") == learner)
            for k, v in tables.items() if not k.startswith("_")}


def particles_of(tables: Tables) -> list[str]:
    """The particles of the sessions' worlds in world order, then any other heard."""
    if "_particles" in tables:
        return tables["_particles"].lazy().collect().to_series().to_list()
    out: list[str] = []
    start = tables.get("session_start")
    if start is not None and "world.particles" in start.lazy().collect_schema().names():
        lists = start.lazy().select("world.particles").collect().to_series().to_list()
        for ps in lists:
            for p in ps or []:
                if p not in out:
                    out.append(p)
    heard = _frame(tables, "utterance", {"particle": STR}).unique(maintain_order=True)
    for p in heard.collect().to_series().drop_nulls().to_list():
        if p not in out:
            out.append(p)
    return out or list(DEFAULT_PARTICLES)


def state_sort_key(state: str, particles: Sequence[str]) -> tuple[int, int, str]:
    """Sort key of a state key: particle order, then parent, ``_yes``, ``_no``."""
    head, _, tail = state.partition("_")
    i = particles.index(head) if head in particles else len(particles)
    return (i, {"": 0, "yes": 1, "no": 2}.get(tail, 3), state)


def _session_order(df: pl.DataFrame, *rest: str) -> pl.DataFrame:
    return df.sort(["participant", "file", *rest], nulls_last=True)


def _splits(tables: Tables) -> pl.LazyFrame:
    """Frozen parents: (file, block, state, split_turn)."""
    return (_frame(tables, "state_split", {"file": STR, "block": STR, "parent": STR,
                                           "turn": INT})
            .group_by("file", "block", "parent").agg(pl.col("turn").min().alias("split_turn"))
            .rename({"parent": "state"}))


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


def _latest(col: str) -> pl.Expr:
    """In a group: ``col`` of the row with the largest ``seq`` among those that set it."""
    return pl.col(col).get(pl.when(pl.col(col).is_not_null()).then(pl.col("seq")).arg_max())


def _turns_lazy(tables: Tables) -> pl.LazyFrame:
    key = ["file", "turn"]
    # The turn protocol (dalog.protocol) allows one perception, one utterance and one
    # reward per turn, so those join as they are; only decisions (one per correction)
    # and corrections need their latest per turn.
    rewards = (_frame(tables, "reward", _session_cols({"seq": INT, "judged_turn": INT,
                                                       "value": INT}))
               .select("file", pl.col("judged_turn").alias("turn"), "participant", "learner",
                       pl.col("value").alias("reward")))
    cols = {"file": STR, "turn": INT, "seq": INT, "object": STR, "word": STR,
            "particle": STR, "label": STR}
    perception = _frame(tables, "perception", cols).select(*key, "object")
    utterance = (_frame(tables, "utterance", cols)
                 .select(*key, "word", "particle", "label", pl.col("seq").alias("_useq")))
    correction = (_frame(tables, "correction", cols).group_by(key)
                  .agg(*[_latest(c).alias(f"_c{c}") for c in ("object", "word", "particle",
                                                             "label")],
                       pl.col("seq").filter(pl.col("label").is_not_null()).max()
                       .alias("_clseq"),
                       pl.lit(True).alias("corrected")))
    decisions = (_frame(tables, "decision", {"file": STR, "turn": INT, "seq": INT,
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


def _turns_of(tables: Tables) -> pl.LazyFrame:
    if "turns" in tables:
        return tables["turns"].lazy()
    return _turns_lazy(tables)


# --------------------------------------------------------------------------- Table I


def utterance_table(tables: Tables, *, particles: Sequence[str] | None = None
                    ) -> pl.DataFrame:
    """Table I: per session, answered ``turns`` and ``<particle>_yes``/``_no`` counts.

    Every session appears (zeros when it has no answered turn); sorted by participant.
    """
    ps = list(particles) if particles is not None else particles_of(tables)
    names = [f"{p}_{lab}" for p in ps for lab in ("yes", "no")]
    counts = (_turns_of(tables)
              .group_by("file")
              .agg(pl.len().cast(INT).alias("turns"),
                   *[((pl.col("particle") == p) & (pl.col("label") == lab)).sum()
                     .cast(INT).alias(f"{p}_{lab}")
                     for p in ps for lab in ("yes", "no")])
              .collect())
    out = (sessions(tables).join(counts, on="file", how="left")
           .with_columns(pl.col("turns", *names).fill_null(0)))
    return _session_order(out)


def durations(tables: Tables, *, short_below: int = DEFAULT_SHORT_BELOW,
              long_from: int = DEFAULT_LONG_FROM) -> pl.DataFrame:
    """Duration group of every session: ``turns`` (answered) and ``group``.

    ``short``: turns < ``short_below``; ``long``: turns >= ``long_from``; else ``middle``.
    """
    counts = _turns_of(tables).group_by("file").agg(pl.len().cast(INT).alias("turns"))
    out = (sessions(tables).lazy().join(counts, on="file", how="left")
           .with_columns(pl.col("turns").fill_null(0))
           .with_columns(group=pl.when(pl.col("turns") < short_below).then(pl.lit("short"))
                         .when(pl.col("turns") >= long_from).then(pl.lit("long"))
                         .otherwise(pl.lit("middle")))
           .collect())
    return _session_order(out)


# --------------------------------------------------------------------------- Table II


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
    snap = tables["q_snapshot"].lazy()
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
    wide, pcols = _wide(tables)
    actions = {a for spec in key_actions.values() for _, _, a in spec}
    cols = [c for c in pcols if _state_action(c)[1] in actions]
    if at_turn is not None:
        wide = wide.filter(pl.col("turn") <= at_turn)
    last = (wide.select(*_WIDE_KEYS, *cols)
            .filter(pl.col("seq") == pl.col("seq").max().over("file", "block"))
            .collect())
    names = {c: _state_action(c) for c in cols}
    snap = (last.unpivot(index=list(_WIDE_KEYS), on=cols, variable_name="_c",
                         value_name="p")
            .with_columns(pl.col("p").cast(FLOAT), pl.col("_c").cast(STR))
            .drop_nulls("p")
            .with_columns(state=pl.col("_c").replace_strict({c: v[0] for c, v in names.items()},
                                                            return_dtype=STR),
                          action=pl.col("_c").replace_strict({c: v[1] for c, v in names.items()},
                                                             return_dtype=STR))
            .lazy())
    keyed = (snap.join(_key_frame(key_actions), on=["learner", "block", "action"],
                       how="inner")
             .filter(pl.col("key_state").is_null() | (pl.col("key_state") == pl.col("state")))
             .join(_splits(tables), on=["file", "block", "state"], how="left")
             .filter(pl.col("split_turn").is_null() | (pl.col("split_turn") > pl.col("turn"))))
    counts = _turns_of(tables).group_by("file").agg(pl.len().cast(INT).alias("turns"))
    out = (keyed.join(counts, on="file", how="left")
           .with_columns(pl.col("turns").fill_null(0), at_turn=pl.col("turn"))
           .select(*OUTCOME_SCHEMA, "key_order")
           .collect())
    return _sort_states(out, particles_of(tables), "_s", "key_order").drop("key_order")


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
    needs_block = _column_names(key_actions)
    ps = particles_of(tables)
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
    base = (sessions(tables).join(durations(tables).select("file", "turns"), on="file",
                                  how="left"))
    if long.is_empty():
        empty = base.with_columns(at_turn=pl.lit(None, dtype=INT))
        if by_state:
            empty = empty.with_columns(state=pl.lit(None, dtype=STR))
        return _session_order(empty)
    name_frame = pl.DataFrame(names, schema={"learner": STR, "block": STR, "state": STR,
                                             "action": STR, "column": STR}, orient="row")
    long = long.join(name_frame, on=["learner", "block", "state", "action"], how="left")
    at = long.group_by("file").agg(pl.col("at_turn").max())
    if not by_state:
        wide = long.pivot(on="column", index="file", values="p")
        out = (base.join(at, on="file", how="left").join(wide, on="file", how="left")
               .select(*SESSION_KEYS, "turns", "at_turn", *order))
        return _session_order(out)
    wide = long.pivot(on="column", index=["file", "state"], values="p")
    out = (base.join(at, on="file", how="left").join(wide, on="file", how="left")
           .select(*SESSION_KEYS, "turns", "at_turn", "state", *order))
    return _sort_states(out.filter(pl.col("state").is_not_null()), ps, "_s").vstack(
        out.filter(pl.col("state").is_null()))


# --------------------------------------------------------------------------- curves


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


def _sort_states(df: pl.DataFrame, particles: Sequence[str], *keys: str) -> pl.DataFrame:
    """Sort by participant, file, then ``keys`` where ``"_s"`` stands for state order."""
    if df.is_empty():
        return df
    order = {s: i for i, s in enumerate(sorted(set(df["state"].to_list()),
                                               key=lambda s: state_sort_key(s, particles)))}
    return (df.with_columns(pl.col("state").replace_strict(order, return_dtype=INT)
                            .alias("_s"))
            .pipe(_session_order, *keys).drop("_s"))


# --------------------------------------------------------------------------- scaffolding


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


def _xlogx(n: int) -> npt.NDArray[np.float64]:
    a = np.arange(n + 1, dtype=np.float64)
    out = np.zeros(n + 1)
    out[1:] = a[1:] * np.log(a[1:])
    return out


def change_points_batch(
    seqs: Sequence[Sequence[int] | npt.NDArray[np.integer]], *,
    min_segment: int = DEFAULT_MIN_SEGMENT, penalty: float | None = None,
) -> list[list[int]]:
    """Exact penalised Bernoulli segmentation of many 0/1 sequences at once.

    Returns, per sequence, the start indices (0-based) of its segments (``[0]`` for one
    segment; ``[]`` for an empty sequence). See the module docstring for the cost; one
    dynamic programme runs over all sequences together (numpy over sequences and
    candidate change points), so its cost is ``O(max_len^2 * len(seqs))``.
    """
    lengths = np.array([len(x) for x in seqs], dtype=np.int64)
    flat = (np.concatenate([np.asarray(x, dtype=np.int64) for x in seqs])
            if len(seqs) else np.zeros(0, dtype=np.int64))
    which, start = _segment_flat(flat, lengths, min_segment, penalty)
    out: list[list[int]] = [[] for _ in seqs]
    for i, st in zip(which.tolist(), start.tolist(), strict=True):
        out[i].append(st)
    return out


def _segment_flat(flat: npt.NDArray[np.int64], lengths: npt.NDArray[np.int64],
                  min_segment: int, penalty: float | None
                  ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Segments of the sequences laid end to end in ``flat`` (``lengths`` each): the
    sequence index and the (local, 0-based) start of every segment, in order."""
    if min_segment < 1:
        raise ValueError("min_segment must be >= 1")
    if flat.size and (flat.min() < 0 or flat.max() > 1):
        raise ValueError("sequences must hold only 0 and 1")
    offsets = np.r_[0, np.cumsum(lengths)[:-1]] if lengths.size else lengths
    which = [np.flatnonzero((lengths > 0) & (lengths < 2 * min_segment))]
    start = [np.zeros(which[0].size, dtype=np.int64)]
    todo = np.flatnonzero(lengths >= 2 * min_segment)
    # Buckets of similar length keep the padding small.
    todo = todo[np.argsort(lengths[todo], kind="stable")]
    for chunk in np.array_split(todo, max(1, math.ceil(todo.size / 256))):
        if chunk.size:
            w, st = _fit_chunk(flat, offsets[chunk], lengths[chunk], min_segment, penalty)
            which.append(chunk[w])
            start.append(st)
    w_all, s_all = np.concatenate(which), np.concatenate(start)
    order = np.lexsort((s_all, w_all))
    return w_all[order], s_all[order]


def _fit_chunk(flat: npt.NDArray[np.int64], offsets: npt.NDArray[np.int64],
               lengths: npt.NDArray[np.int64], min_segment: int, penalty: float | None
               ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    n_max = int(lengths.max())
    s_count = lengths.size
    rows = np.repeat(np.arange(s_count), lengths)
    local = np.arange(rows.size) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    x = np.zeros((s_count, n_max), dtype=np.int64)
    x[rows, local] = flat[np.repeat(offsets, lengths) + local]
    k = np.zeros((s_count, n_max + 1), dtype=np.int64)
    np.cumsum(x, axis=1, out=k[:, 1:])
    pen = (np.full(s_count, float(penalty)) if penalty is not None
           else DEFAULT_PENALTY_SCALE * np.log(np.maximum(lengths, 2)))
    xl = _xlogx(n_max)
    f = np.full((s_count, n_max + 1), np.inf)
    f[:, 0] = -pen  # the first segment pays no change-point penalty
    back = np.zeros((s_count, n_max + 1), dtype=np.int64)
    for t in range(min_segment, n_max + 1):
        s = np.arange(0, t - min_segment + 1)
        m = t - s
        kk = k[:, t:t + 1] - k[:, s]
        cost = f[:, s] + xl[m][None, :] - xl[kk] - xl[m[None, :] - kk] + pen[:, None]
        j = np.argmin(cost, axis=1)
        f[:, t] = cost[np.arange(s_count), j]
        back[:, t] = s[j]
    # Backtrack every sequence at once, from its end to 0.
    which, start = [], []
    cur = lengths.copy()
    alive = np.arange(s_count)
    while alive.size:
        prev = back[alive, cur[alive]]
        which.append(alive)
        start.append(prev)
        cur[alive] = prev
        alive = alive[prev > 0]
    return np.concatenate(which), np.concatenate(start)


def change_points(x: Sequence[int] | npt.NDArray[np.integer], *,
                  min_segment: int = DEFAULT_MIN_SEGMENT, penalty: float | None = None
                  ) -> list[int]:
    """Segment start indices of one 0/1 sequence (see :func:`change_points_batch`)."""
    return change_points_batch([x], min_segment=min_segment, penalty=penalty)[0]


def segment_cost(x: Sequence[int]) -> float:
    """Bernoulli negative log-likelihood of ``x`` at its maximum-likelihood rate."""
    m, k = len(x), int(sum(x))
    xl = _xlogx(max(m, 1))
    return float(xl[m] - xl[k] - xl[m - k])


STAGE_SCHEMA: Final[dict[str, pl.DataType]] = {
    "file": STR, "participant": STR, "learner": STR, "particle": STR, "stage": INT,
    "start_turn": INT, "end_turn": INT, "n": INT, "n_no": INT, "no_ratio": FLOAT,
}


def stages(tables: Tables, *, min_segment: int = DEFAULT_MIN_SEGMENT,
           penalty: float | None = None) -> pl.DataFrame:
    """Stages of the No-ratio per session and particle (see the module docstring).

    One row per stage: its number (from 1), first and last turn, utterances ``n``,
    No-utterances ``n_no`` and ``no_ratio``. The stage boundaries are the ``start_turn``
    of stages 2, 3, ...
    """
    t = (_turns_of(tables)
         .filter(pl.col("particle").is_not_null() & pl.col("label").is_not_null())
         .select("file", "participant", "learner", "particle", "turn",
                 (pl.col("label") == "no").cast(INT).alias("x"))
         .sort("file", "particle", "turn")
         .collect())
    if t.is_empty():
        return pl.DataFrame(schema=STAGE_SCHEMA)
    new = (t.select((pl.col("file") != pl.col("file").shift())
                    | (pl.col("particle") != pl.col("particle").shift()))
           .to_series().fill_null(True).to_numpy())
    first_row = np.flatnonzero(new)
    lengths = np.diff(np.r_[first_row, t.height])
    x = t["x"].to_numpy()
    turn = t["turn"].to_numpy()
    which, start = _segment_flat(x, lengths, min_segment, penalty)
    seg = first_row[which] + start  # global row of each stage's first utterance
    is_last = np.r_[which[1:] != which[:-1], True]
    end = np.where(is_last, first_row[which] + lengths[which], np.r_[seg[1:], 0])
    k = np.r_[0, np.cumsum(x)]
    run_start = np.flatnonzero(np.r_[True, which[1:] != which[:-1]])
    stage = np.arange(which.size) - np.repeat(run_start, np.diff(np.r_[run_start,
                                                                       which.size]))
    long = t.select("file", "participant", "learner", "particle")[seg].with_columns(
        pl.Series("stage", stage + 1, dtype=INT),
        pl.Series("start_turn", turn[seg], dtype=INT),
        pl.Series("end_turn", turn[end - 1], dtype=INT),
        pl.Series("n", end - seg, dtype=INT),
        pl.Series("n_no", k[end] - k[seg], dtype=INT),
    ).with_columns(no_ratio=pl.col("n_no") / pl.col("n")).select(list(STAGE_SCHEMA))
    return _particle_order(long, particles_of(tables), "stage")


def _particle_order(df: pl.DataFrame, particles: Sequence[str], *rest: str) -> pl.DataFrame:
    order = {p: i for i, p in enumerate(particles)}
    extra = {p: len(order) + i for i, p in enumerate(sorted(
        set(df["particle"].drop_nulls().to_list()) - set(order)))}
    return (df.with_columns(pl.col("particle").replace_strict(order | extra, default=None,
                                                              return_dtype=INT).alias("_o"))
            .pipe(_session_order, "_o", *rest).drop("_o"))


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


# --------------------------------------------------------------------------- all at once


def all_tables(tables: Tables, *, at_turn: int | None = None,
               threshold: float = DEFAULT_THRESHOLD, min_segment: int = DEFAULT_MIN_SEGMENT,
               penalty: float | None = None, threads: int = 4) -> dict[str, pl.DataFrame]:
    """Every analysis table of the sessions, the per-turn table computed once.

    With ``threads > 1`` the tables are computed concurrently (polars and numpy release
    the GIL): curves and criterion, which do not need the per-turn table, start while it
    is computed. ``threads = 1`` computes them one after the other.
    """
    from concurrent.futures import Future, ThreadPoolExecutor

    def later(t: Tables) -> dict[str, Callable[[], pl.DataFrame]]:
        return {
            "outcomes": lambda: outcome_table(t, at_turn=at_turn),
            "stages": lambda: stages(t, min_segment=min_segment, penalty=penalty),
            "tightening": lambda: tightening(t),
            "walk": lambda: yes_no_walk(t),
            "utterances": lambda: utterance_table(t),
            "durations": lambda: durations(t),
        }

    first: dict[str, Callable[[], pl.DataFrame]] = {
        "curves": lambda: curves(tables),
        "criterion": lambda: turns_to_criterion(tables, threshold=threshold),
    }
    if threads <= 1:
        t = with_turns(tables)
        done = {name: job() for name, job in (first | later(t)).items()}
    else:
        with ThreadPoolExecutor(max_workers=threads) as pool:
            futures: dict[str, Future[pl.DataFrame]] = {
                name: pool.submit(job) for name, job in first.items()}
            t = with_turns(tables)
            futures |= {name: pool.submit(job) for name, job in later(t).items()}
            done = {name: f.result() for name, f in futures.items()}
    done["turns"] = turns(t)
    order = ("turns", "utterances", "durations", "outcomes", "curves", "criterion", "walk",
             "stages", "tightening")
    return {name: done[name] for name in order}


# --------------------------------------------------------------------------- rendering


def to_markdown(df: pl.DataFrame, *, digits: int = 3) -> str:
    """``df`` as a GitHub markdown table (floats to ``digits`` places, nulls empty)."""

    def cell(v: object) -> str:
        if v is None:
            return ""
        if isinstance(v, float):
            return f"{v:.{digits}f}"
        if isinstance(v, list | tuple):
            return ", ".join(cell(x) for x in v)
        return str(v).replace("|", "\\|")

    lines = ["| " + " | ".join(c.replace("|", "\\|") for c in df.columns) + " |",
             "|" + "|".join("---" for _ in df.columns) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in df.iter_rows()]
    return "\n".join(lines) + "\n"


def concat_frames(frames: Iterable[pl.DataFrame]) -> pl.DataFrame:
    """Concatenate analysis frames of several calls (columns unioned)."""
    return pl.concat(list(frames), how="diagonal_relaxed")
