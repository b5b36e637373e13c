"""The paper's results as checks: Table II's cells (Experiment 1) and the claims of Sec.
III-D (Experiment 2), evaluated on simulated sessions.

A simulated persona is reduced to **measures**: per (parameter set, seed) session, a few
numbers (:func:`measures`): for the switching learner the six Table II probabilities at
the end; for the stepwise learner how far ka is learned at turns 68, 94, 105 and at the
end, which states split, nee, nods, the memory of true and untrue pairs, tightenings.

A :class:`Claim` is one sentence of Sec. III-D turned into a statistic over the measures
of the participants it is about (pooled over their sessions) and a rule the statistic
must meet. Thresholds, decided before any simulation and used everywhere:

* **learned**: probability >= 0.9 (:data:`dalog.analysis.DEFAULT_THRESHOLD`);
  **almost learned** >= 0.8; **does X**: X's probability above 0.5.
* **ka learned**: ``ka_score`` = min(P(nod | the state of a Yes-question), P(shake | the
  state of a No-question)) >= 0.9; before a split both questions use ``ka``, so the score
  is at most 0.5.
* "In most sessions" = the median over sessions; "about half" = a fraction in
  [0.25, 0.75]; "roughly equal" = medians within 0.15.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np
import numpy.typing as npt

from dalog.analysis import DEFAULT_THRESHOLD
from dalog.analysis.stats import paired_bootstrap_means
from dalog.teachers.batch import ClosedLoopResult
from dalog.teachers.persona import TABLE2_CELLS

F64 = npt.NDArray[np.float64]
Measures = Mapping[str, F64]  # name -> (P, S)
Runs = Mapping[str, Measures]  # persona -> measures

LEARNED: Final = DEFAULT_THRESHOLD
ALMOST: Final = 0.8
#: Turns at which Sec. III-D compares S1, S9 and S12 (and S1's and S9's ends).
CHECKPOINTS: Final = (68, 94, 105)
TRUE_PAIRS: Final = ("apple_apple", "banana_banana", "apple_tasty", "banana_tasty")
WRONG_PAIRS: Final = ("apple_banana", "banana_apple")


# --------------------------------------------------------------------------- measures


def _ka_score(res: ClosedLoopResult, at: int | None) -> F64:
    return np.minimum(res.used("motion", "ka", "yes", "nod", at),
                      res.used("motion", "ka", "no", "shake", at))


def measures(res: ClosedLoopResult) -> dict[str, F64]:
    """The numbers the checks read, per session (P, S) (see the module doc)."""
    if res.learner == "switching":
        return {cell: res.prob(b, p, a) for cell, (b, p, a) in TABLE2_CELLS.items()}
    out: dict[str, F64] = {f"ka@{t}": _ka_score(res, t) for t in CHECKPOINTS}
    out["ka"] = _ka_score(res, None)
    split = {(b, p): res.split(b, p) for b in ("motion", "speech") for p in ("yo", "ne", "ka")}
    out["ne_split"] = (split["motion", "ne"] | split["speech", "ne"]).astype(np.float64)
    out["ka_split"] = split["motion", "ka"].astype(np.float64)
    out["all_split"] = np.logical_and.reduce(list(split.values())).astype(np.float64)
    out["nee_ne_yes"] = res.used("speech", "ne", "yes", "nee")
    for p in ("yo", "ka"):
        out[f"nod_{p}_yes"] = res.used("motion", p, "yes", "nod")
    out["true_pairs"] = np.min([res.prob("memory", k, "consistent") for k in TRUE_PAIRS], 0)
    out["wrong_consistent"] = np.min(
        [res.prob("memory", k, "consistent") for k in WRONG_PAIRS], axis=0)
    out["wrong_inconsistent"] = np.min(
        [res.prob("memory", k, "inconsistent") for k in WRONG_PAIRS], axis=0)
    out["all_particles"] = np.min(
        [res.used("motion", p, "yes", "nod") for p in ("yo", "ne", "ka")]
        + [res.used("motion", "ka", "no", "shake")], axis=0)
    out["tightenings"] = (res.arrays["tightened"] >= 0).sum(axis=-1).astype(np.float64)
    return out


# --------------------------------------------------------------------------- claims


def _pool(runs: Runs, names: Sequence[str], key: str) -> F64:
    """The measure ``key`` of every session of ``names``, seeds concatenated (P, n*S)."""
    return np.concatenate([runs[n][key] for n in names], axis=1)


def _median(key: str) -> Callable[[Runs, Sequence[str]], F64]:
    def stat(runs: Runs, names: Sequence[str]) -> F64:
        out: F64 = np.median(_pool(runs, names, key), axis=1)
        return out
    return stat


def _fraction(key: str) -> Callable[[Runs, Sequence[str]], F64]:
    def stat(runs: Runs, names: Sequence[str]) -> F64:
        out: F64 = np.mean(_pool(runs, names, key) > 0.5, axis=1)
        return out
    return stat


def _median_where(key: str, cond: str, want: bool) -> Callable[[Runs, Sequence[str]], F64]:
    """Median of ``key`` over the sessions whose ``cond`` is ``want`` (NaN: none)."""
    def stat(runs: Runs, names: Sequence[str]) -> F64:
        x, c = _pool(runs, names, key), _pool(runs, names, cond) > 0.5
        masked = np.where(c == want, x, np.nan)
        out = np.full(x.shape[0], np.nan)
        ok = (c == want).any(axis=1)
        out[ok] = np.nanmedian(masked[ok], axis=1)
        return out
    return stat


def _median_gap(key: str) -> Callable[[Runs, Sequence[str]], F64]:
    """|median(first) - median(second)| of two participants' ``key``."""
    def stat(runs: Runs, names: Sequence[str]) -> F64:
        a, b = (np.median(runs[n][key], axis=1) for n in names)
        out: F64 = np.abs(a - b)
        return out
    return stat


def _paired_lower(key: str) -> Callable[[Runs, Sequence[str]], F64]:
    """The lower end of the 90 % paired-bootstrap interval of mean(first) - mean(second)
    over the same seeds."""
    def stat(runs: Runs, names: Sequence[str]) -> F64:
        a, b = (runs[n][key] for n in names)
        return paired_bootstrap_means(a, b)[1]
    return stat


Kind = Literal["pooled", "each"]


@dataclass(frozen=True)
class Claim:
    """One claim of Sec. III-D as a check: ``lo <= statistic <= hi``."""

    key: str
    text: str
    source: str
    participants: tuple[str, ...]
    measure: str
    statistic: Callable[[Runs, Sequence[str]], F64]
    lo: float = -np.inf
    hi: float = np.inf
    #: pooled: evaluated on any subset of the participants (a held-out half's share);
    #: each: needs every participant (across halves: counted only in the total).
    kind: Kind = "pooled"
    scale: float = 1.0  # of the statistic, for the margin

    @property
    def rule(self) -> str:
        if np.isfinite(self.lo) and np.isfinite(self.hi):
            return f"in [{self.lo:g}, {self.hi:g}]"
        return f">= {self.lo:g}" if np.isfinite(self.lo) else f"<= {self.hi:g}"

    def names_in(self, half: Sequence[str] | None) -> tuple[str, ...]:
        """The participants evaluated within ``half`` (all for None; () if the claim
        cannot be evaluated there)."""
        if half is None:
            return self.participants
        mine = tuple(n for n in self.participants if n in half)
        if self.kind == "each" and len(mine) < len(self.participants):
            return ()
        return mine

    def evaluate(self, runs: Runs, names: Sequence[str]) -> tuple[F64, npt.NDArray[np.bool_],
                                                                    F64]:
        """Per parameter set: the statistic, whether the claim holds, and its margin
        (distance inside the rule, negative outside, in units of ``scale``, clipped to
        [-1, 1])."""
        x = self.statistic(runs, names)
        holds = (x >= self.lo) & (x <= self.hi) & np.isfinite(x)
        margin = np.minimum(x - self.lo, self.hi - x) / self.scale
        margin = np.where(np.isfinite(x), np.clip(margin, -1.0, 1.0), -1.0)
        return x, holds, margin


SHORT_YES: Final = ("S2", "S7", "S8", "S11")
SHORT: Final = ("S2", "S6", "S7", "S8", "S11")
MIDDLE_FOUR: Final = ("S3", "S4", "S5", "S10")
MIDDLE: Final = (*MIDDLE_FOUR, "S12")
LONG: Final = ("S1", "S9")

CLAIMS: Final[tuple[Claim, ...]] = (
    Claim("short-nods", "short group without No-utterances: the robot learned to nod to "
          "yo and ka", "Sec. III-D-1", SHORT_YES,
          "median P(nod) for Yes-utterances with yo and with ka at the end (the lower)",
          lambda r, n: np.minimum(_median("nod_yo_yes")(r, n), _median("nod_ka_yes")(r, n)),
          lo=LEARNED),
    Claim("short-ne-split", "short group without No-utterances: the ne state split in 2 of "
          "4 participants", "Sec. III-D-1", SHORT_YES,
          "fraction of sessions with a ne split (motion or speech)", _fraction("ne_split"),
          lo=0.25, hi=0.75),
    Claim("short-nee-after-split", "short group: where ne split, the robot learned to "
          "respond nee to Yes-utterances", "Sec. III-D-1", SHORT_YES,
          "median P(nee | ne, Yes) at the end, sessions with a ne split",
          _median_where("nee_ne_yes", "ne_split", True), lo=0.5),
    Claim("short-no-nee-unsplit", "short group: without a ne split, regular responses "
          "(nee) were not learned", "Sec. III-D-1", SHORT_YES,
          "median P(nee | ne) at the end, sessions without a ne split",
          _median_where("nee_ne_yes", "ne_split", False), hi=LEARNED - 1e-9),
    Claim("short-memory", "short group: each fruit memorized with its name and with "
          "'looks tasty' as corresponding pairs", "Sec. III-D-1", SHORT,
          "median of the lowest P(consistent) of the four true pairs, at the end",
          _median("true_pairs"), lo=0.5),
    Claim("middle-wrong-pairs", "middle group: apple and 'banana' (and vice versa) "
          "memorized as corresponding pairs", "Sec. III-D-2", MIDDLE,
          "median of the lower P(consistent) of the two untrue pairs, at the end",
          _median("wrong_consistent"), lo=0.5),
    Claim("middle-no-ka-split", "middle group: 4 of 5 could not split ka (motion)",
          "Sec. III-D-2", MIDDLE_FOUR, "fraction of sessions with a ka motion split",
          _fraction("ka_split"), hi=0.5),
    Claim("middle-ka-unlearned", "middle group: the robot could not learn to nod to Yes- "
          "and shake to No-questions", "Sec. III-D-2", MIDDLE_FOUR,
          "median ka_score at the end", _median("ka"), hi=LEARNED - 1e-9),
    Claim("S12-all-split", "S12: every particle's state split, in motion and in speech",
          "Sec. III-D-2", ("S12",), "fraction of sessions with all six splits",
          _fraction("all_split"), lo=0.5),
    Claim("S12-ka-68", "S12: ka not learned after 68 utterances", "Sec. III-D-2, Fig. 8",
          ("S12",), "median ka_score at turn 68", _median("ka@68"), hi=LEARNED - 1e-9),
    Claim("S1-ka-68", "S1: ka almost learned at 68 utterances", "Sec. III-D-3, Fig. 9",
          ("S1",), "median ka_score at turn 68", _median("ka@68"), lo=ALMOST),
    Claim("S1-ka-94", "S1: ka completely learned by the end (94)", "Sec. III-D-3, Fig. 9",
          ("S1",), "median ka_score at turn 94", _median("ka@94"), lo=LEARNED),
    Claim("S9-ka-105", "S9: ka learned by the end (105)", "Sec. III-D-3, Fig. 10", ("S9",),
          "median ka_score at turn 105", _median("ka@105"), lo=LEARNED),
    Claim("S1-ahead-S9", "S1 (tightened) ahead of S9 (not) at 68 utterances",
          "Sec. III-D-3, Figs. 9-10", ("S1", "S9"),
          "lower end of the 90 % paired-bootstrap interval of mean ka_score@68, S1 - S9",
          _paired_lower("ka@68"), lo=0.0, kind="each"),
    Claim("S9-like-S12", "S9 and S12 roughly equal at 68 utterances", "Sec. III-D-3",
          ("S9", "S12"), "|median ka_score@68 of S9 - of S12|", _median_gap("ka@68"),
          hi=0.15, kind="each"),
    Claim("S1-ahead-S12", "S1 almost learned at 68 where S12 had not", "Sec. III-D-3",
          ("S1", "S12"),
          "lower end of the 90 % paired-bootstrap interval of mean ka_score@68, S1 - S12",
          _paired_lower("ka@68"), lo=0.0, kind="each"),
    Claim("long-not-banana", "long group: finally learned that an apple is NOT 'banana'",
          "Sec. III-D-3", LONG,
          "median of the lower P(inconsistent) of the two untrue pairs, at the end",
          _median("wrong_inconsistent"), lo=0.5),
    Claim("long-all-particles", "long group: all sentence-final particles learned almost "
          "correctly", "Sec. III-D-3", LONG,
          "median of the lowest of P(nod | yo, ne, ka Yes-state), P(shake | ka No-state)",
          _median("all_particles"), lo=ALMOST),
    Claim("S1-four-tightenings", "S1 tightened the evaluation four times",
          "Sec. III-C", ("S1",), "median number of situations tightened",
          _median("tightenings"), lo=4.0, scale=4.0),
    Claim("tightening-seen", "tightening emerged in S1, S3, S4, S7 and S11", "Sec. III-C",
          ("S1", "S3", "S4", "S7", "S11"), "fraction of their sessions with a tightening",
          lambda r, n: np.mean(_pool(r, n, "tightenings") >= 1, axis=1), lo=0.5),
)
