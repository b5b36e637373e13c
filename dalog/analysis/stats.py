"""Statistics for comparisons over simulated seeds, pure numpy (no I/O, no global state).

What every comparison dalog prints uses (docs/MODEL.md, "Reporting"):

* :func:`interval`: the median and the 5-95 % interval over seeds (numpy's linear
  quantiles).
* **Censored times to criterion.** A session that never reaches a criterion is censored
  at its last turn, not dropped: :func:`kaplan_meier` (the product-limit estimate of
  P(not reached by t)) and :func:`km_median` (the first time the estimate falls to 0.5 or
  below; None when it never does: "not reached by half"); :func:`reached` the fraction
  that reached it; :func:`restricted_mean` the mean of ``min(time, horizon)`` with every
  censored session counted at ``horizon`` (defined even when few reach the criterion).
* **Paired bootstrap** (:func:`paired_bootstrap`): conditions run on the same seeds are
  compared by resampling *seeds* (the same resample for both conditions), giving the
  difference of a statistic and its percentile interval. The resampling generator is
  numpy's Philox with a fixed key, so an interval is the same on every run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]
Bool = npt.NDArray[np.bool_]
ArrayLike = npt.ArrayLike

DEFAULT_LEVEL: Final = 0.9
DEFAULT_RESAMPLES: Final = 2000


@dataclass(frozen=True)
class Interval:
    """An estimate with a (``level``) interval, and the number of seeds behind it."""

    estimate: float
    lo: float
    hi: float
    n: int
    level: float = DEFAULT_LEVEL

    def excludes_zero(self) -> bool:
        return self.lo > 0.0 or self.hi < 0.0

    def __str__(self) -> str:
        return f"{self.estimate:.3g} [{self.lo:.3g}, {self.hi:.3g}]"


def interval(x: ArrayLike, level: float = DEFAULT_LEVEL) -> Interval:
    """Median and central ``level`` interval of ``x`` (numpy's linear quantiles)."""
    a = np.asarray(x, dtype=np.float64).reshape(-1)
    if a.size == 0:
        raise ValueError("interval of no values")
    tail = (1.0 - level) / 2.0
    lo, med, hi = np.quantile(a, [tail, 0.5, 1.0 - tail])
    return Interval(float(med), float(lo), float(hi), int(a.size), level)


def kaplan_meier(times: ArrayLike, observed: ArrayLike) -> tuple[F64, F64]:
    """The product-limit estimate: distinct event times and S(t) just after each.

    ``times``: the turn a session reached the criterion, or the turn it was last seen
    (censored) when ``observed`` is False. At a time with both, events come first (the
    usual convention: a session censored at t was still at risk at t).
    """
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    e = np.asarray(observed, dtype=np.bool_).reshape(-1)
    if t.shape != e.shape:
        raise ValueError("times and observed differ in length")
    event_times = np.unique(t[e])
    survival = np.empty(len(event_times))
    s = 1.0
    for i, u in enumerate(event_times):
        at_risk = int(np.count_nonzero(t >= u))
        events = int(np.count_nonzero((t == u) & e))
        s *= 1.0 - events / at_risk
        survival[i] = s
    return event_times, survival


def km_median(times: ArrayLike, observed: ArrayLike) -> float | None:
    """The Kaplan-Meier median: the first event time with S(t) <= 0.5 (None: never)."""
    t, s = kaplan_meier(times, observed)
    hit = np.flatnonzero(s <= 0.5)
    return float(t[hit[0]]) if hit.size else None


def reached(observed: ArrayLike) -> float:
    """The fraction of sessions that reached the criterion."""
    e = np.asarray(observed, dtype=np.bool_).reshape(-1)
    return float(e.mean()) if e.size else float("nan")


def restricted_mean(times: ArrayLike, observed: ArrayLike, horizon: float) -> float:
    """Mean of min(time, horizon), a censored session counting as ``horizon`` (all
    sessions must be followed to ``horizon``: then this is the area under S(t))."""
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    e = np.asarray(observed, dtype=np.bool_).reshape(-1)
    return float(np.where(e, np.minimum(t, horizon), horizon).mean())


def paired_bootstrap(a: ArrayLike, b: ArrayLike,
                     stat: Callable[[F64], float] = lambda x: float(np.mean(x)), *,
                     resamples: int = DEFAULT_RESAMPLES, level: float = DEFAULT_LEVEL,
                     key: int = 0) -> Interval:
    """``stat(a) - stat(b)`` with a percentile interval from resampling the pairs.

    ``a`` and ``b`` are per-seed values of two conditions on the same seeds (rows may be
    vectors: ``stat`` then reduces the first axis, e.g. a censored statistic over
    (time, observed) rows). Each resample draws seed indices with replacement and applies
    them to both conditions.
    """
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    if x.shape[0] != y.shape[0] or x.shape[0] == 0:
        raise ValueError("paired samples need the same, non-zero number of seeds")
    n = x.shape[0]
    gen = np.random.Generator(np.random.Philox(key=key))
    idx = gen.integers(0, n, size=(resamples, n))
    diffs = np.asarray([stat(x[i]) - stat(y[i]) for i in idx], dtype=np.float64)
    tail = (1.0 - level) / 2.0
    lo, hi = np.quantile(diffs, [tail, 1.0 - tail])
    return Interval(stat(x) - stat(y), float(lo), float(hi), n, level)


def paired_bootstrap_means(a: ArrayLike, b: ArrayLike, *,
                           resamples: int = DEFAULT_RESAMPLES, level: float = DEFAULT_LEVEL,
                           key: int = 0) -> tuple[F64, F64, F64]:
    """:func:`paired_bootstrap` of the mean for many rows at once: ``a`` and ``b`` are
    (P, seeds); returns the differences of the means and the interval ends, each (P,).
    The resamples are :func:`paired_bootstrap`'s (same generator, same key), applied as
    counts: a resample's mean is ``counts @ d / seeds``."""
    x = np.atleast_2d(np.asarray(a, dtype=np.float64))
    y = np.atleast_2d(np.asarray(b, dtype=np.float64))
    if x.shape != y.shape or x.shape[1] == 0:
        raise ValueError("paired samples need the same, non-zero number of seeds")
    n = x.shape[1]
    gen = np.random.Generator(np.random.Philox(key=key))
    idx = gen.integers(0, n, size=(resamples, n))
    counts = np.zeros((resamples, n))
    np.add.at(counts, (np.repeat(np.arange(resamples), n), idx.reshape(-1)), 1.0)
    d = x - y
    means = d @ counts.T / n  # (P, resamples)
    tail = (1.0 - level) / 2.0
    lo, hi = np.quantile(means, [tail, 1.0 - tail], axis=1)
    return d.mean(axis=1), lo, hi


def censored_rows(times: ArrayLike, horizon: int) -> F64:
    """Per-seed rows (time, observed) from criterion turns (-1 or None: not reached),
    for :func:`paired_bootstrap` of censored statistics."""
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    seen = (t >= 0) & (t <= horizon)
    return np.stack([np.where(seen, t, horizon), seen.astype(np.float64)], axis=1)


def rmst_of_rows(horizon: float) -> Callable[[F64], float]:
    """The restricted mean of (time, observed) rows, for :func:`paired_bootstrap`."""
    def stat(rows: F64) -> float:
        return restricted_mean(rows[:, 0], rows[:, 1] > 0, horizon)
    return stat


def reached_of_rows(rows: F64) -> float:
    """The fraction reached of (time, observed) rows, for :func:`paired_bootstrap`."""
    return reached(rows[:, 1] > 0)
