"""Proper scores of Table II: right *and* sharp, against a null computed in the same run.

Counting the cells whose paper value falls inside the simulated 5-95 % interval rewards
wide intervals: an interval of [0, 1] holds every value. The scores here do not:

* **CRPS** (continuous ranked probability score) of the paper's value ``x`` under the
  simulated distribution of the seeds' values ``X``: ``E|X - x| - E|X - X'| / 2`` (lower
  is better; 0 only for a point mass at ``x``). A wide distribution pays its spread, a
  narrow one far from ``x`` pays the distance. Computed exactly from the samples (the
  sorted-sample form of the second term).
* **Interval score** of the 90 % interval ``[lo, hi]`` (Gneiting & Raftery 2007):
  ``(hi - lo) + (2 / 0.1) * (lo - x if x < lo) + (2 / 0.1) * (x - hi if x > hi)``.
* **Percentile** of the paper's value in the simulated distribution (mid-rank: the share
  of seeds below, plus half the share equal).

The **null** is the mismatched participant: each participant's paper row scored against
*another* participant's simulated distribution of the same cell, averaged over the other
participants. It knows everything the model knows except which participant it is, so a
model that only reproduces the average participant scores no better than it. **Skill** =
``1 - mean score / mean null score`` (0: no better than the null; 1: perfect), per Table
II column and overall, with a percentile **bootstrap interval over seeds**: each resample
draws the seed indices with replacement, the same for every participant, and recomputes
both the model's and the null's score on them (a paired comparison). The resamples come
from numpy's Philox with a fixed key, so an interval is the same on every run.

Everything is a pure function of arrays: (cells R, seeds S) of simulated values, the
paper's values (R,), and the participant and column of each cell.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

LEVEL: Final = 0.9
#: Interval widths: a hit with a narrower interval is *sharp*, one with a wider is *wide*.
SHARP: Final = 0.3
WIDE: Final = 0.5
RESAMPLES: Final = 1000
BOOTSTRAP_KEY: Final = 21


def crps(samples: npt.ArrayLike, x: npt.ArrayLike) -> F64:
    """CRPS of ``x`` (shape ``(...)``) under the empirical distribution of ``samples``
    (shape ``(..., S)``): ``mean|X - x| - mean|X - X'| / 2``. NaN samples (a recorded
    dataset with fewer sessions for one participant) are left out; no sample: NaN."""
    s = np.sort(np.asarray(samples, dtype=np.float64), axis=-1)  # NaN last
    v = np.asarray(x, dtype=np.float64)
    ok = ~np.isnan(s)
    n = ok.sum(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        first = np.where(ok, np.abs(s - v[..., None]), 0.0).sum(axis=-1) / n
        i = np.arange(1, s.shape[-1] + 1)
        nn = n[..., None]
        weights = np.where(i <= nn, (2.0 * i - nn - 1) / (nn * nn), 0.0)
        second = (np.where(ok, s, 0.0) * weights).sum(axis=-1)
        out: F64 = np.where(n > 0, first - second, np.nan)
    return out


def interval_score(lo: npt.ArrayLike, hi: npt.ArrayLike, x: npt.ArrayLike,
                   level: float = LEVEL) -> F64:
    """The interval score of ``[lo, hi]`` as a ``level`` central interval for ``x``."""
    lo_, hi_, v = (np.asarray(a, dtype=np.float64) for a in (lo, hi, x))
    alpha = 1.0 - level
    out: F64 = ((hi_ - lo_) + (2.0 / alpha) * np.maximum(lo_ - v, 0.0)
                + (2.0 / alpha) * np.maximum(v - hi_, 0.0))
    return out


def percentile(samples: npt.ArrayLike, x: npt.ArrayLike) -> F64:
    """Mid-rank percentile (0..1) of ``x`` among ``samples`` (last axis)."""
    s = np.asarray(samples, dtype=np.float64)
    v = np.asarray(x, dtype=np.float64)[..., None]
    n = (~np.isnan(s)).sum(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        out: F64 = ((s < v).sum(axis=-1) + 0.5 * (s == v).sum(axis=-1)) / n
    return out


def interval_of(samples: npt.ArrayLike, level: float = LEVEL) -> tuple[F64, F64]:
    """The central ``level`` interval of ``samples`` (last axis)."""
    tail = (1.0 - level) / 2.0
    s = np.asarray(samples, dtype=np.float64)
    if np.isnan(s).any():
        with warnings.catch_warnings():  # a row of NaN only: NaN ends
            warnings.simplefilter("ignore", RuntimeWarning)
            lo, hi = np.nanquantile(s, [tail, 1.0 - tail], axis=-1)
        return lo, hi
    lo, hi = np.quantile(s, [tail, 1.0 - tail], axis=-1)
    return lo, hi


def inside(paper: npt.ArrayLike, lo: npt.ArrayLike, hi: npt.ArrayLike
           ) -> npt.NDArray[np.bool_]:
    """Whether each paper value lies in its interval (a *hit*)."""
    x = np.asarray(paper)
    out: npt.NDArray[np.bool_] = (np.asarray(lo) <= x) & (x <= np.asarray(hi))
    return out


def mismatched(samples: npt.ArrayLike, paper: npt.ArrayLike, participant: Sequence[str],
               column: Sequence[str]) -> F64:
    """The null CRPS of every cell: its paper value scored against each *other*
    participant's samples of the same column, averaged (NaN where no other has it)."""
    s = np.asarray(samples, dtype=np.float64)
    x = np.asarray(paper, dtype=np.float64)
    who = np.asarray(participant)
    col = np.asarray(column)
    out = np.full(len(x), np.nan)
    for c in dict.fromkeys(column):
        rows = np.flatnonzero(col == c)
        if len(rows) < 2:
            continue
        # (own row i, other row j): x_i scored under row j's samples
        pair = crps(s[rows][None, :, :], x[rows][:, None])
        other = who[rows][:, None] != who[rows][None, :]
        out[rows] = np.where(other, pair, 0.0).sum(axis=1) / other.sum(axis=1)
    return out


@dataclass(frozen=True)
class Skill:
    """``1 - score/null`` with its bootstrap interval over seeds, and the two means."""

    value: float
    lo: float
    hi: float
    score: float
    null: float
    cells: int

    def __str__(self) -> str:
        return f"{self.value:.3f} [{self.lo:.3f}, {self.hi:.3f}]"


@dataclass(frozen=True)
class CellScores:
    """Every cell's proper scores and interval (arrays (R,)); see the module doc."""

    participant: tuple[str, ...]
    column: tuple[str, ...]
    paper: F64
    lo: F64
    hi: F64
    median: F64
    crps: F64
    null: F64
    interval: F64
    percentile: F64

    @property
    def inside(self) -> npt.NDArray[np.bool_]:
        return inside(self.paper, self.lo, self.hi)

    def skill(self, mask: npt.ArrayLike | None = None) -> float:
        """The CRPS skill over the cells of ``mask`` (no bootstrap: what ``dalog fit``
        maximises)."""
        return skill_of(self.crps[None, :], self.null[None, :], mask).value

    @property
    def width(self) -> F64:
        out: F64 = self.hi - self.lo
        return out

    def counts(self, mask: npt.NDArray[np.bool_] | None = None) -> dict[str, int]:
        """Hits (inside), sharp hits (width < SHARP), wide hits (width > WIDE), cells."""
        m = np.ones(len(self.paper), dtype=np.bool_) if mask is None else mask
        hit = self.inside & m
        return {"inside": int(hit.sum()), "sharp": int((hit & (self.width < SHARP)).sum()),
                "wide": int((hit & (self.width > WIDE)).sum()), "cells": int(m.sum())}


def cell_scores(samples: npt.ArrayLike, paper: npt.ArrayLike, participant: Sequence[str],
                column: Sequence[str]) -> CellScores:
    """Every cell's scores from its samples (R, S)."""
    s = np.asarray(samples, dtype=np.float64)
    x = np.asarray(paper, dtype=np.float64)
    lo, hi = interval_of(s)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        median = np.nanmedian(s, axis=-1)
    return CellScores(
        participant=tuple(participant), column=tuple(column), paper=x, lo=lo, hi=hi,
        median=median, crps=crps(s, x),
        null=mismatched(s, x, participant, column),
        interval=interval_score(lo, hi, x),
        percentile=percentile(s, x))


def resampled(samples: npt.ArrayLike, paper: npt.ArrayLike, participant: Sequence[str],
              column: Sequence[str], *, resamples: int = RESAMPLES, key: int = BOOTSTRAP_KEY
              ) -> tuple[F64, F64]:
    """The model's and the null's CRPS of every cell, on the seeds as simulated (row 0)
    and on ``resamples`` bootstrap resamples of the seeds (rows 1..): two (1 + B, R)."""
    s = np.asarray(samples, dtype=np.float64)
    x = np.asarray(paper, dtype=np.float64)
    n = s.shape[-1]
    gen = np.random.Generator(np.random.Philox(key=key))
    idx = np.concatenate([np.arange(n)[None, :], gen.integers(0, n, size=(resamples, n))])
    model = np.empty((len(idx), len(x)))
    null = np.empty((len(idx), len(x)))
    for b, i in enumerate(idx):
        sub = s[:, i]
        model[b] = crps(sub, x)
        null[b] = mismatched(sub, x, participant, column)
    return model, null


def skill_of(model: F64, null: F64, mask: npt.ArrayLike | None = None,
             level: float = LEVEL) -> Skill:
    """:class:`Skill` over the cells of ``mask`` from :func:`resampled`'s arrays."""
    m = np.ones(model.shape[1], dtype=np.bool_) if mask is None else np.asarray(
        mask, dtype=np.bool_)
    m = m & np.isfinite(null[0])
    if not m.any():  # no other participant to mismatch against: no skill
        nan = float("nan")
        return Skill(nan, nan, nan, nan, nan, 0)
    sc = model[:, m].mean(axis=1)
    nu = null[:, m].mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        sk = np.where(nu > 0, 1.0 - sc / nu, np.nan)
    tail = (1.0 - level) / 2.0
    boot = sk[1:]
    lo, hi = (np.nanquantile(boot, [tail, 1.0 - tail]) if np.isfinite(boot).any()
              else (np.nan, np.nan))
    return Skill(float(sk[0]), float(lo), float(hi), float(sc[0]), float(nu[0]), int(m.sum()))


def skill_value(samples: npt.ArrayLike, paper: npt.ArrayLike, participant: Sequence[str],
                column: Sequence[str], mask: npt.ArrayLike | None = None) -> float:
    """The skill alone, on the seeds as simulated (no bootstrap): what ``fit`` maximises."""
    s = np.asarray(samples, dtype=np.float64)
    x = np.asarray(paper, dtype=np.float64)
    return skill_of(crps(s, x)[None, :], mismatched(s, x, participant, column)[None, :],
                    mask).value
