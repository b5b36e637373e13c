"""Shared pieces of the analysis: frame types, dtypes, defaults, sessions, particles,
state order and the splits (see :mod:`dalog.analysis` for the decisions)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Final

import polars as pl

Frame = pl.DataFrame | pl.LazyFrame
Tables = Mapping[str, Frame]

STR: Final = pl.String()
INT: Final = pl.Int64()
FLOAT: Final = pl.Float64()
BOOL: Final = pl.Boolean()

SESSION_KEYS: Final = ("file", "participant", "learner")

DEFAULT_PARTICLES: Final = ("yo", "ne", "ka")
DEFAULT_THRESHOLD: Final = 0.9
DEFAULT_MIN_SEGMENT: Final = 5
DEFAULT_PENALTY_SCALE: Final = 1.5
DEFAULT_SHORT_BELOW: Final = 30
DEFAULT_LONG_FROM: Final = 90


# --------------------------------------------------------------------------- helpers


#: The events a Reward causes (with the Reward itself): an Undo takes them back.
REWARD_KINDS: Final = ("reward", "q_snapshot", "q_values", "state_split", "policy_change")


def frame_of(tables: Tables, kind: str, cols: Mapping[str, pl.DataType]) -> pl.LazyFrame:
    """``tables[kind]`` as a lazy frame with exactly ``cols`` (missing ones null), without
    what an Undo took back (:func:`kept`)."""
    t = tables.get(kind)
    if t is None:
        return pl.LazyFrame(schema=dict(cols))
    lf = kept(tables, kind, t.lazy())
    have = set(lf.collect_schema().names())
    return lf.select([pl.col(c).cast(dt) if c in have else pl.lit(None, dtype=dt).alias(c)
                      for c, dt in cols.items()])


def session_cols(extra: Mapping[str, pl.DataType] | None = None) -> dict[str, pl.DataType]:
    return {"file": STR, "participant": STR, "learner": STR, **(extra or {})}


def collect(lf: pl.LazyFrame) -> pl.DataFrame:
    """``lf`` computed by polars' streaming engine: memory bounded by the query (its
    joins' and groups' state, its result), not by the rows it reads."""
    return lf.collect(engine="streaming")


def sessions(tables: Tables) -> pl.DataFrame:
    """Every session the tables know (``file``, ``participant``, ``learner``), by file:
    the ``sessions`` index when there is one, else every file any event table names."""
    if "_sessions" in tables:
        return tables["_sessions"].lazy().collect()
    if "sessions" in tables:
        return collect(frame_of(tables, "sessions", session_cols()).sort("file"))
    kinds = ("session_start", "perception", "utterance", "reward", "session_end")
    parts = [frame_of(tables, k, session_cols()) for k in kinds if k in tables]
    if not parts:
        return pl.DataFrame(schema=session_cols())
    return collect(pl.concat(parts).unique(subset="file", keep="first", maintain_order=True)
                   .sort("file"))


def answered(tables: Tables) -> pl.LazyFrame:
    """Answered turns per session (``file``, ``turns``): its rewards not undone (the
    protocol allows one per turn), as the sessions index counted them, else counted."""
    index = tables.get("sessions")
    if index is not None and "turns" in index.lazy().collect_schema().names():
        return index.lazy().select(pl.col("file").cast(STR), pl.col("turns").cast(INT))
    return (frame_of(tables, "reward", {"file": STR, "turn": INT}).group_by("file")
            .agg(pl.len().cast(INT).alias("turns")))


def of_learner(tables: Tables, learner: str) -> dict[str, pl.LazyFrame]:
    """The sessions of one learner only (every table filtered on ``learner``; of the
    cached tables of :func:`with_turns` only the particles kept)."""
    return {k: v.lazy() if k == "_particles" else v.lazy().filter(pl.col("learner") == learner)
            for k, v in tables.items() if k == "_particles" or not k.startswith("_")}


def particles_of(tables: Tables) -> list[str]:
    """The particles of the sessions' worlds in world order, then any other heard."""
    if "_particles" in tables:
        return tables["_particles"].lazy().collect().to_series().to_list()
    out: list[str] = []
    start = tables.get("session_start")
    if start is not None and "world.particles" in start.lazy().collect_schema().names():
        world = (start.lazy().select(pl.col("world.particles").explode().alias("p"))
                 .drop_nulls().unique(maintain_order=True))
        out.extend(collect(world).to_series().to_list())
    heard = frame_of(tables, "utterance", {"particle": STR}).drop_nulls().unique()
    for p in sorted(collect(heard).to_series().to_list()):
        if p not in out:
            out.append(p)
    return out or list(DEFAULT_PARTICLES)


def state_sort_key(state: str, particles: Sequence[str]) -> tuple[int, int, str]:
    """Sort key of a state key: particle order, then parent, ``_yes``, ``_no``."""
    head, _, tail = state.partition("_")
    i = particles.index(head) if head in particles else len(particles)
    return (i, {"": 0, "yes": 1, "no": 2}.get(tail, 3), state)


def session_order(df: pl.DataFrame, *rest: str) -> pl.DataFrame:
    return df.sort(["participant", "file", *rest], nulls_last=True)


def split_rows(tables: Tables) -> pl.LazyFrame:
    """Frozen parents: (file, block, state, split_turn)."""
    return (frame_of(tables, "state_split", {"file": STR, "block": STR, "parent": STR,
                                           "turn": INT})
            .group_by("file", "block", "parent").agg(pl.col("turn").min().alias("split_turn"))
            .rename({"parent": "state"}))


def sort_states(df: pl.DataFrame, particles: Sequence[str], *keys: str) -> pl.DataFrame:
    """Sort by participant, file, then ``keys`` where ``"_s"`` stands for state order."""
    if df.is_empty():
        return df
    order = {s: i for i, s in enumerate(sorted(set(df["state"].to_list()),
                                               key=lambda s: state_sort_key(s, particles)))}
    return (df.with_columns(pl.col("state").replace_strict(order, return_dtype=INT)
                            .alias("_s"))
            .pipe(session_order, *keys).drop("_s"))


def particle_order(df: pl.DataFrame, particles: Sequence[str], *rest: str) -> pl.DataFrame:
    order = {p: i for i, p in enumerate(particles)}
    extra = {p: len(order) + i for i, p in enumerate(sorted(
        set(df["particle"].drop_nulls().to_list()) - set(order)))}
    return (df.with_columns(pl.col("particle").replace_strict(order | extra, default=None,
                                                              return_dtype=INT).alias("_o"))
            .pipe(session_order, "_o", *rest).drop("_o"))



def kept(tables: Tables, kind: str, lf: pl.LazyFrame) -> pl.LazyFrame:
    """The rows of ``lf`` (the table ``kind`` of ``tables``) that an Undo did not take back.

    An Undo (CONTRACTS.md) takes back one Reward (``undone_seq``) and everything derived
    from it; the learner's restored tables follow it as QSnapshots of the same turn. So at
    a turn with an Undo, a reward-caused row (:data:`REWARD_KINDS`) is kept only if it is
    the turn's kept Reward (one not undone) or came after it; a turn whose every reward
    was undone keeps none. Other turns and other kinds are as recorded.
    """
    undo = tables.get("undo")
    if kind not in REWARD_KINDS or undo is None:
        return lf
    undo_turns = _undo_turns(tables, undo.lazy())
    if undo_turns is None:
        return lf
    return (lf.join(undo_turns.lazy(), on=["file", "turn"], how="left", maintain_order="left")
            .filter(pl.col("_undo").is_null()
                    | (pl.col("_kept").is_not_null() & (pl.col("seq") >= pl.col("_kept"))))
            .drop("_kept", "_undo"))


def _undo_turns(tables: Tables, undo: pl.LazyFrame) -> pl.DataFrame | None:
    """(file, turn, _kept = the seq of its kept Reward or null, _undo) of every turn with
    an Undo, or None when there is none (a small frame: undos are rare)."""
    if collect(undo.select(pl.len())).item() == 0:
        return None
    cols = {"file": STR, "turn": INT, "seq": INT, "undone_seq": INT}
    reward = tables.get("reward")
    undone = undo.select([pl.col(c).cast(cols[c]) for c in ("file", "undone_seq")])
    if reward is None:  # the undone rewards' turns are the undos' own
        touched = undo.select(pl.col("file").cast(STR), pl.col("turn").cast(INT))
        kept_seq = touched.unique().with_columns(_kept=pl.lit(None, dtype=INT))
    else:
        rewards = reward.lazy().select([pl.col(c).cast(cols[c]) for c in ("file", "turn",
                                                                            "seq")])
        is_undone = rewards.join(undone, left_on=["file", "seq"],
                                 right_on=["file", "undone_seq"], how="semi")
        kept_seq = (is_undone.select("file", "turn").unique()
                    .join(rewards.join(undone, left_on=["file", "seq"],
                                       right_on=["file", "undone_seq"], how="anti"),
                          on=["file", "turn"], how="left")
                    .group_by("file", "turn").agg(pl.col("seq").max().alias("_kept")))
    return collect(kept_seq.with_columns(_undo=pl.lit(True)))
