"""Stages of the No-ratio: exact penalised Bernoulli change points (see
:mod:`dalog.analysis`, "Scaffolding measures")."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Final

import numpy as np
import numpy.typing as npt
import polars as pl

from dalog.analysis._base import (
    DEFAULT_MIN_SEGMENT,
    DEFAULT_PENALTY_SCALE,
    FLOAT,
    INT,
    STR,
    Tables,
    collect,
    particle_order,
    particles_of,
)
from dalog.analysis.turns import turns_of
from dalog.errors import ParameterError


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


#: The longest sequence (utterances of one particle in one session) that :func:`stages`
#: segments unless told otherwise: the exact segmentation takes time quadratic in it
#: (~16 s for three sequences of 20,000, ~100 s at 50,000 on one core).
MAX_STAGE_UTTERANCES: Final = 50_000


def stages(tables: Tables, *, min_segment: int = DEFAULT_MIN_SEGMENT,
           penalty: float | None = None, max_utterances: int | None = MAX_STAGE_UTTERANCES
           ) -> pl.DataFrame:
    """Stages of the No-ratio per session and particle (see the module docstring).

    One row per stage: its number (from 1), first and last turn, utterances ``n``,
    No-utterances ``n_no`` and ``no_ratio``. The stage boundaries are the ``start_turn``
    of stages 2, 3, ... A sequence of more than ``max_utterances`` utterances (None: no
    limit) is a ParameterError naming session and particle, before any segmentation.
    """
    return stages_of_ranges([tables], min_segment=min_segment, penalty=penalty,
                            max_utterances=max_utterances)


def stages_of_ranges(ranges: Iterable[Tables], *, min_segment: int = DEFAULT_MIN_SEGMENT,
                     penalty: float | None = None,
                     max_utterances: int | None = MAX_STAGE_UTTERANCES) -> pl.DataFrame:
    """:func:`stages` of sessions given a turn range at a time, in turn order
    (:func:`dalog.analysis.batches.across_ranges`; each with the same ``"_particles"``):
    the utterances' labels are gathered range by range (a few bytes each, at most
    ``max_utterances`` per sequence), then segmented."""
    rows: list[pl.DataFrame] = []
    counts: dict[tuple[str, str], int] = {}
    particles: list[str] | None = None
    for tables in ranges:
        if particles is None:
            particles = particles_of(tables)
        part = collect(turns_of(tables)
                       .filter(pl.col("particle").is_not_null() & pl.col("label").is_not_null())
                       .select("file", "participant", "learner", "particle", "turn",
                               (pl.col("label") == "no").cast(pl.Int8).alias("x")))
        for file, particle, n in part.group_by("file", "particle").len().iter_rows():
            counts[(file, particle)] = counts.get((file, particle), 0) + n
            if max_utterances is not None and counts[(file, particle)] > max_utterances:
                raise ParameterError(
                    f"{file}: more than {max_utterances:,} utterances with '{particle}'; "
                    "stages segments at most that many per session and particle (the "
                    "exact segmentation takes time quadratic in them): raise the limit "
                    "(dalog table stages --max-utterances N, 0 for none)")
        rows.append(part)
    t = (pl.concat(rows) if rows else pl.DataFrame()).sort("file", "particle", "turn")
    if t.is_empty():
        return pl.DataFrame(schema=STAGE_SCHEMA)
    return _stages_of(t, particles or [], min_segment, penalty)


def _stages_of(t: pl.DataFrame, particles: Sequence[str], min_segment: int,
               penalty: float | None) -> pl.DataFrame:
    """The stages of ``t``: rows (file, participant, learner, particle, turn, x = a
    No-utterance) by file, particle and turn."""
    new = (t.select((pl.col("file") != pl.col("file").shift())
                    | (pl.col("particle") != pl.col("particle").shift()))
           .to_series().fill_null(True).to_numpy())
    first_row = np.flatnonzero(new)
    lengths = np.diff(np.r_[first_row, t.height])
    x = t["x"].cast(INT).to_numpy()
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
    return particle_order(long, particles, "stage")


