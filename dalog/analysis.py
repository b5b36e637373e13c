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
  a Correction (by ``seq``); word, particle and text likewise from the Utterance and
  Corrections; its ``label`` is the last non-null label of the Utterance and the turn's
  Corrections. ``motion``/``speech``/``belief`` are those of the turn's last Decision (the
  one the reward judged); null when the recording has no decisions.
* **Probabilities** come from ``q_values`` (the tidy QSnapshot table). A state frozen by a
  split (its ``StateSplit`` at turn ``t``) is kept by the learner in later snapshots; here
  its curve ends at ``t`` and it is left out of outcomes at turns ``>= t``.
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
  costs go to the earliest change point.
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
from collections.abc import Iterable, Mapping, Sequence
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
    kinds = ("session_start", "perception", "utterance", "reward", "session_end")
    parts = [_frame(tables, k, _session_cols()) for k in kinds if k in tables]
    if not parts:
        return pl.DataFrame(schema=_session_cols())
    return (pl.concat(parts).unique(subset="file", keep="first", maintain_order=True)
            .sort("file").collect())


def particles_of(tables: Tables) -> list[str]:
    """The particles of the sessions' worlds in world order, then any other heard."""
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
    """``tables`` plus their :func:`turns` under ``"turns"``, computed once for reuse."""
    out = dict(tables)
    out["turns"] = turns(tables)
    return out


def _turns_lazy(tables: Tables) -> pl.LazyFrame:
    rewards = (_frame(tables, "reward", _session_cols({"seq": INT, "judged_turn": INT,
                                                       "value": INT}))
               .rename({"judged_turn": "turn", "value": "reward"})
               .sort("seq")
               .group_by("file", "turn")
               .agg(pl.col("participant", "learner", "reward").last()))
    cols = {"file": STR, "turn": INT, "seq": INT, "object": STR, "word": STR,
            "particle": STR, "label": STR}
    perception = _frame(tables, "perception", cols).with_columns(corrected=pl.lit(False))
    utterance = _frame(tables, "utterance", cols).with_columns(corrected=pl.lit(False))
    correction = _frame(tables, "correction", cols).with_columns(corrected=pl.lit(True))
    inputs = (pl.concat([perception, utterance, correction])
              .sort("file", "turn", "seq")
              .group_by("file", "turn")
              .agg(pl.col("object", "word", "particle", "label").drop_nulls().last(),
                   pl.col("corrected").any()))
    decisions = (_frame(tables, "decision", {"file": STR, "turn": INT, "seq": INT,
                                             "motion": STR, "speech": STR, "belief": STR})
                 .sort("seq")
                 .group_by("file", "turn")
                 .agg(pl.col("motion", "speech", "belief").last()))
    return (rewards
            .join(inputs, on=["file", "turn"], how="left")
            .join(decisions, on=["file", "turn"], how="left")
            .with_columns(pl.col("corrected").fill_null(False))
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


def _q_values(tables: Tables) -> pl.LazyFrame:
    return _frame(tables, "q_values", _session_cols(
        {"seq": INT, "turn": INT, "block": STR, "state": STR, "action": STR,
         "q": FLOAT, "p": FLOAT}))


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
    q = _q_values(tables)
    if at_turn is not None:
        q = q.filter(pl.col("turn") <= at_turn)
    last = (q.group_by("file", "block")
            .agg(pl.col("seq").max().alias("_seq")))
    snap = (q.join(last, left_on=["file", "block", "seq"], right_on=["file", "block", "_seq"],
                   how="semi"))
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
                  = KEY_ACTIONS) -> pl.DataFrame:
    """Table II: one row per session, one column per key (state, action) probability.

    Columns are ``<state>.<action>`` (``<state>.<block>.<action>`` where the same action
    of two blocks could meet in one state), in particle and key-action order; ``at_turn``
    is the latest snapshot turn used. Sessions without snapshots have nulls.
    """
    long = outcomes(tables, at_turn=at_turn, key_actions=key_actions)
    needs_block = _column_names(key_actions)
    names = {(lrn, b, st, a): (f"{st}.{b}.{a}" if needs_block.get((lrn, b, a), False)
                               else f"{st}.{a}")
             for lrn, b, st, a in long.select("learner", "block", "state", "action")
             .unique(maintain_order=True).iter_rows()}
    long = long.with_columns(column=pl.Series(
        [names[k] for k in long.select("learner", "block", "state", "action").iter_rows()],
        dtype=STR))
    order = list(dict.fromkeys(long["column"].to_list()))
    base = (sessions(tables).join(durations(tables).select("file", "turns"), on="file",
                                  how="left"))
    if long.is_empty():
        return _session_order(base.with_columns(at_turn=pl.lit(None, dtype=INT)))
    at = long.group_by("file").agg(pl.col("at_turn").max())
    wide = long.pivot(on="column", index="file", values="p")
    out = (base.join(at, on="file", how="left").join(wide, on="file", how="left")
           .select(*SESSION_KEYS, "turns", "at_turn", *order))
    return _session_order(out)


# --------------------------------------------------------------------------- curves


CURVE_SCHEMA: Final[dict[str, pl.DataType]] = {
    "file": STR, "participant": STR, "learner": STR, "block": STR, "state": STR,
    "action": STR, "turn": INT, "p": FLOAT, "q": FLOAT,
}


def _curves_lazy(tables: Tables, blocks: Sequence[str] | None) -> pl.LazyFrame:
    q = _q_values(tables)
    if blocks is not None:
        q = q.filter(pl.col("block").is_in(list(blocks)))
    q = (q.join(_splits(tables), on=["file", "block", "state"], how="left")
         .filter(pl.col("split_turn").is_null() | (pl.col("turn") <= pl.col("split_turn"))))
    # One snapshot per block per turn (the last, should a turn hold more).
    q = q.filter(pl.col("seq") == pl.col("seq").max().over("file", "block", "turn"))
    return q.select(list(CURVE_SCHEMA))


def curves(tables: Tables, *, blocks: Sequence[str] | None = None) -> pl.DataFrame:
    """Learning curves: probability (and Q) of every action of every state by turn.

    One row per session, block, state, action and rewarded turn (``p`` after that
    turn's update). A split parent's curve ends at its split turn; its children start
    there. ``blocks`` limits the blocks (default all). Sorted by participant, file,
    block, state, action, turn.
    """
    return _session_order(_curves_lazy(tables, blocks).collect(),
                          "block", "state", "action", "turn")


def _correct_frame(correct: Mapping[str, Mapping[str, Mapping[str, str]]]) -> pl.LazyFrame:
    rows = [(lrn, b, s, a) for lrn, blocks in correct.items()
            for b, states in blocks.items() for s, a in states.items()]
    return pl.LazyFrame(rows, schema={"learner": STR, "block": STR, "state": STR,
                                      "correct": STR}, orient="row")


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
    cf = _correct_frame(correct)
    exact = cf.filter(pl.col("state") != "*")
    default = cf.filter(pl.col("state") == "*").drop("state").rename({"correct": "default"})
    c = (_curves_lazy(tables, None)
         .join(exact, on=["learner", "block", "state"], how="left")
         .join(default, on=["learner", "block"], how="left")
         .with_columns(pl.coalesce("correct", "default").alias("correct"))
         .filter(pl.col("action") == pl.col("correct")))
    group = ["file", "participant", "learner", "block", "state", "action"]
    last_bad = pl.col("turn").filter(pl.col("p") <= threshold).max().over(group)
    agg = (c.with_columns(_last_bad=last_bad)
           .sort("turn")
           .group_by(group)
           .agg(pl.col("turn").first().alias("first_turn"),
                pl.col("turn").last().alias("last_turn"),
                pl.col("p").last().alias("final_p"),
                pl.col("turn").filter(pl.col("_last_bad").is_null()
                                      | (pl.col("turn") > pl.col("_last_bad")))
                .min().alias("criterion_turn"))
           .select(list(CRITERION_SCHEMA)))
    out = agg.collect()
    ps = particles_of(tables)
    return _sort_states(out, ps, "block", "_s")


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
    t = (_turns_of(tables)
         .filter(pl.col("particle").is_not_null() & pl.col("label").is_not_null())
         .sort("file", "turn")
         .with_columns(step=pl.when(pl.col("label") == "yes").then(1).otherwise(-1)
                       .cast(INT))
         .with_columns(n=pl.int_range(1, pl.len() + 1, dtype=INT).over("file", "particle"),
                       cum=pl.col("step").cum_sum().over("file", "particle"))
         .select(list(WALK_SCHEMA))
         .collect())
    return _session_order(t, "particle", "turn")


def _xlogx(n: int) -> npt.NDArray[np.float64]:
    a = np.arange(n + 1, dtype=np.float64)
    out = np.zeros(n + 1)
    out[1:] = a[1:] * np.log(a[1:])
    return out


def _default_penalty(n: int) -> float:
    return DEFAULT_PENALTY_SCALE * math.log(max(n, 2))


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
    if min_segment < 1:
        raise ValueError("min_segment must be >= 1")
    lengths = np.array([len(s) for s in seqs], dtype=np.int64)
    out: list[list[int]] = [[] if n == 0 else [0] for n in lengths]
    todo = np.flatnonzero(lengths >= 2 * min_segment)
    if todo.size == 0:
        return out
    # Process sequences in buckets of similar length so padding stays small.
    todo = todo[np.argsort(lengths[todo], kind="stable")]
    for chunk in np.array_split(todo, max(1, math.ceil(todo.size / 256))):
        _fit_chunk(seqs, chunk, lengths, min_segment, penalty, out)
    return out


def _fit_chunk(seqs: Sequence[Sequence[int] | npt.NDArray[np.integer]],
               idx: npt.NDArray[np.int64], lengths: npt.NDArray[np.int64],
               min_segment: int, penalty: float | None, out: list[list[int]]) -> None:
    n_max = int(lengths[idx].max())
    s_count = idx.size
    x = np.zeros((s_count, n_max), dtype=np.int64)
    for row, i in enumerate(idx):
        x[row, :lengths[i]] = np.asarray(seqs[i], dtype=np.int64)
    if x.min() < 0 or x.max() > 1:
        raise ValueError("sequences must hold only 0 and 1")
    k = np.zeros((s_count, n_max + 1), dtype=np.int64)
    np.cumsum(x, axis=1, out=k[:, 1:])
    pen = np.array([penalty if penalty is not None else _default_penalty(int(lengths[i]))
                    for i in idx])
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
    for row, i in enumerate(idx):
        starts = []
        t = int(lengths[i])
        while t > 0:
            t = int(back[row, t])
            starts.append(t)
        out[i] = starts[::-1]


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
         .sort("file", "turn")
         .group_by("file", "participant", "learner", "particle", maintain_order=True)
         .agg(pl.col("turn"), (pl.col("label") == "no").cast(pl.Int8()).alias("x"))
         .collect())
    if t.is_empty():
        return pl.DataFrame(schema=STAGE_SCHEMA)
    xs = [np.asarray(v, dtype=np.int64) for v in t["x"].to_list()]
    starts = change_points_batch(xs, min_segment=min_segment, penalty=penalty)
    seg = [np.searchsorted(st, np.arange(len(x)), side="right")
           for st, x in zip(starts, xs, strict=True)]
    long = (t.with_columns(pl.Series("stage", [s.tolist() for s in seg],
                                     dtype=pl.List(INT)))
            .explode("turn", "x", "stage")
            .group_by("file", "participant", "learner", "particle", "stage")
            .agg(pl.col("turn").min().alias("start_turn"),
                 pl.col("turn").max().alias("end_turn"),
                 pl.len().cast(INT).alias("n"),
                 pl.col("x").cast(INT).sum().alias("n_no"))
            .with_columns(no_ratio=pl.col("n_no") / pl.col("n"))
            .select(list(STAGE_SCHEMA)))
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
    situation = ["file", "participant", "learner", "label", "particle", "motion", "speech"]
    runs = (_turns_of(tables)
            .drop_nulls(["label", "particle", "motion", "speech", "reward"])
            .sort("file", "turn")
            .with_columns(run=pl.col("reward").rle_id().over(situation))
            .group_by(*situation, "run")
            .agg(pl.col("reward").first(), pl.col("turn").min().alias("start"),
                 pl.col("turn").max().alias("end"), pl.len().cast(INT).alias("len"))
            .sort(*situation, "run")
            .with_columns(pl.col("reward", "start", "len").shift(-1).over(situation)
                          .name.prefix("next_"))
            .filter((pl.col("reward") == 1) & (pl.col("next_reward") == -1)
                    & (pl.col("len") >= min_plus) & (pl.col("next_len") >= min_minus))
            .select(*situation,
                    pl.col("start").alias("first_plus_turn"),
                    pl.col("end").alias("last_plus_turn"),
                    pl.col("next_start").alias("minus_turn"),
                    pl.col("len").alias("n_plus"),
                    pl.col("next_len").alias("n_minus"))
            .select(list(TIGHTENING_SCHEMA))
            .collect())
    return _session_order(runs, "minus_turn", "particle", "label")


# --------------------------------------------------------------------------- all at once


def all_tables(tables: Tables, *, at_turn: int | None = None,
               threshold: float = DEFAULT_THRESHOLD, min_segment: int = DEFAULT_MIN_SEGMENT,
               penalty: float | None = None) -> dict[str, pl.DataFrame]:
    """Every analysis table of the sessions, the per-turn table computed once."""
    t = with_turns(tables)
    return {
        "turns": turns(t),
        "utterances": utterance_table(t),
        "durations": durations(t),
        "outcomes": outcome_table(t, at_turn=at_turn),
        "curves": curves(t),
        "criterion": turns_to_criterion(t, threshold=threshold),
        "walk": yes_no_walk(t),
        "stages": stages(t, min_segment=min_segment, penalty=penalty),
        "tightening": tightening(t),
    }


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

    lines = ["| " + " | ".join(df.columns) + " |",
             "|" + "|".join("---" for _ in df.columns) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in df.iter_rows()]
    return "\n".join(lines) + "\n"


def concat_frames(frames: Iterable[pl.DataFrame]) -> pl.DataFrame:
    """Concatenate analysis frames of several calls (columns unioned)."""
    return pl.concat(list(frames), how="diagonal_relaxed")
