"""The learning figure's data: P(correct response) per session and turn, and its median
and band over the sessions per turn (:func:`learning_bands`).

Over sessions of at most :data:`dalog.figures.data.EXACT_TURNS` turns every turn is a
point. A longer session is binned like the other figures' (:mod:`dalog.figures.data`,
*long sessions are drawn binned*), computed :data:`~dalog.figures.data.CHUNK_TURNS`
turns (whole bins) at a time with the turn filter pushed into the scan: per bin of each
series the median keeps its first, lowest, highest and last point
(:func:`dalog.figures.data.thin`), and
each kept point carries the bin's band envelope (lowest ``lo``, highest ``hi``) and its
fewest sessions (``n``), so the drawn band covers every pixel the full band covers.
"""

from __future__ import annotations

from collections.abc import Sequence

import polars as pl

from dalog import analysis as an
from dalog.analysis._base import collect
from dalog.analysis.curves import curves_lazy
from dalog.errors import DalogError
from dalog.figures import data

Tables = an.Tables
_STR = pl.String()
_SERIES = ["group", "learner", "particle", "label"]


def bin_width(tables: Tables) -> int:
    """Turns per bin of the learning figure of ``tables``: by its longest session's last
    rewarded turn (:func:`dalog.figures.data.bin_width`)."""
    return data.bin_width(data.last_turn(tables))


def learning_bands(tables: Tables, *, block: str, particles: Sequence[str],
                   lo: float = 0.05, hi: float = 0.95, width: int | None = None
                   ) -> pl.DataFrame:
    """:func:`bands` of :func:`correct_curves` of ``block`` for ``particles``; binned by
    ``width`` turns (default :func:`bin_width`, 1 unless the longest session has more
    than :data:`~dalog.figures.data.EXACT_TURNS` turns; module docstring), in memory
    bounded by a chunk of turns."""
    if width is None:
        width = bin_width(tables)
    if width <= 1:
        return bands(correct_curves(tables, block=block, particles=particles), lo=lo, hi=hi)
    parts = []
    for first, end in data.chunks(width, data.last_turn(tables)):
        these = (pl.col("turn") >= first) & (pl.col("turn") < end)
        chunk = correct_curves(tables, block=block, particles=particles, snapshots=these)
        parts.append(_binned(bands(chunk, lo=lo, hi=hi), width))
    return pl.concat(parts).sort([*_SERIES, "turn"])


def _binned(exact: pl.DataFrame, width: int) -> pl.DataFrame:
    """``exact`` bands (:func:`bands`) per bin of ``width`` turns: the median's M4 points,
    each with the bin's lowest ``lo``, highest ``hi`` and fewest ``n``."""
    points = data.thin(exact.lazy(), _SERIES, width=width, y="median")
    bin_ = (pl.col("turn") // width).alias("_bin")
    envelope = exact.group_by(*_SERIES, bin_).agg(
        pl.col("n").min(), pl.col("lo").min(), pl.col("hi").max())
    return (points.with_columns(bin_)
            .join(envelope, on=[*_SERIES, "_bin"], how="left", maintain_order="left")
            .select(exact.columns))


def session_groups(tables: Tables) -> pl.DataFrame:
    """file -> group (persona, else participant) and learner."""
    info = data.session_info(tables)
    return info.select("file", "learner",
                       pl.coalesce("teacher", "participant").alias("group"))


def correct_curves(tables: Tables, *, block: str, particles: Sequence[str] | None = None,
                   snapshots: pl.Expr | None = None) -> pl.DataFrame:
    """P(correct response) by turn, per session, particle and utterance label (of the
    ``snapshots`` only, a filter pushed into the scan, when given).

    Columns file, group, learner, particle, label, turn, p, state, action
    (:mod:`dalog.figures.data`'s docstring: *correct response*, *group*).
    """
    ps = list(particles) if particles is not None else an.particles_of(tables)
    rows = []
    for learner in an.sessions(tables)["learner"].unique(maintain_order=True).to_list():
        spec = an.CORRECT_RESPONSES.get(learner, {}).get(block, {})
        for p in ps:
            for label in ("yes", "no"):
                action = data.correct_action_for(spec, p, label)
                if action is not None:
                    rows.append((learner, p, label, action))
    schema = {"file": _STR, "group": _STR, "learner": _STR, "particle": _STR,
              "label": _STR, "turn": pl.Int64(), "p": pl.Float64(), "state": _STR,
              "action": _STR}
    if not rows:
        return pl.DataFrame(schema=schema)
    want = pl.LazyFrame(rows, schema={"learner": _STR, "particle": _STR, "label": _STR,
                                      "action": _STR}, orient="row")
    splits = data.split_turns(tables, block=block).rename({"state": "particle",
                                                           "turn": "split_turn"})
    # The state a label's utterance uses: the child from the split turn on, else the parent.
    used = (pl.when(pl.col("variant") == "").then(
        pl.col("split_turn").is_null() | (pl.col("turn") < pl.col("split_turn")))
        .otherwise((pl.col("variant") == pl.col("label"))
                   & (pl.col("turn") >= pl.col("split_turn"))))
    # One streaming query: the snapshots' states are exploded and filtered to the correct
    # actions a morsel at a time, never held all at once.
    out = collect(curves_lazy(tables, [block], snapshots=snapshots)
                  .with_columns(data.particle_of(pl.col("state")).alias("particle"),
                                data.variant_of(pl.col("state")).alias("variant"))
                  .filter(pl.col("particle").is_in(ps))
                  .join(splits.lazy(), on=["file", "particle"], how="left")
                  .join(want, on=["learner", "particle", "action"], how="inner")
                  .filter(used)
                  .join(session_groups(tables).drop("learner").lazy(), on="file", how="left")
                  .select(list(schema)))
    return out.sort("group", "learner", "particle", "label", "file", "turn")


def bands(curves: pl.DataFrame, *, lo: float = 0.05, hi: float = 0.95) -> pl.DataFrame:
    """Median and [``lo``, ``hi``] quantiles per group, learner, particle, label and turn
    over the sessions (``n``) of :func:`correct_curves`."""
    if not 0.0 <= lo < 0.5 < hi <= 1.0:
        raise DalogError(f"band [{lo}, {hi}]: expected 0 <= lo < 0.5 < hi <= 1")
    keys = ["group", "learner", "particle", "label", "turn"]
    return (curves.group_by(keys)
            .agg(pl.len().cast(pl.Int64()).alias("n"),
                 pl.col("p").median().alias("median"),
                 pl.col("p").quantile(lo, interpolation="linear").alias("lo"),
                 pl.col("p").quantile(hi, interpolation="linear").alias("hi"))
            .sort(keys))
