"""The paper's claims about Experiment 2 as checks on simulated sessions.

A simulated persona is reduced to **measures** (:mod:`dalog.replication.measures`): per
(parameter set, seed) session, a few numbers. A :class:`Claim` is one sentence of the
paper, quoted with its section, turned into a statistic over the measures of the
participants it names and a rule the statistic must meet. The reading of each sentence is
the plainest faithful one, and a claim about named participants is checked on those
participants, each of them (docs/MODEL.md, "Reading the paper's claims"). Thresholds,
decided before any simulation and used everywhere:

* **learned**: probability >= 0.9 (:data:`dalog.analysis.DEFAULT_THRESHOLD`);
  **almost learned** >= 0.8; **does X** (and "learned to X" in a session of a few turns
  per particle): X's probability above 0.5.
* **ka learned**: ``ka_score`` = min(P(nod | the state of a Yes-question), P(shake | the
  state of a No-question)) >= 0.9; before a split both questions use ``ka``, so the score
  is at most 0.5.
* A participant's value is the median over its sessions; "X happened for a participant"
  = in at least half of its sessions; "roughly equal" = medians within 0.15; "about six
  times" = a median count in [4, 8].

**Halves.** The claims are split into a *fit* half and a *held-out* half by their order in
the paper: the first, third, fifth, ... claim of :data:`CLAIMS` is fit, the others held
out. The rule was fixed before any fit was run; ``dalog fit`` chooses on the fit half only.

What a persona script does by construction (how often it tightens, how many No-utterances
it gives) is not the model's doing: those sentences are **persona checks**
(:mod:`dalog.replication.persona_checks`), reported apart and not counted in the score.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np
import numpy.typing as npt

from dalog.analysis import DEFAULT_THRESHOLD
from dalog.analysis.stats import paired_bootstrap_means

F64 = npt.NDArray[np.float64]
Measures = Mapping[str, F64]  # name -> (P, S)
Runs = Mapping[str, Measures]  # persona -> measures
Half = Literal["fit", "held-out"]
Statistic = Callable[[Runs, Sequence[str]], F64]

LEARNED: Final = DEFAULT_THRESHOLD
ALMOST: Final = 0.8
DOES: Final = 0.5
ROUGHLY: Final = 0.15
#: "Ahead": the lower end of the paired interval strictly above 0.
AHEAD: Final = 1e-9


# --------------------------------------------------------------------------- statistics


def median_of(runs: Runs, name: str, key: str) -> F64:
    """One participant's median of ``key`` over its sessions, per parameter set (NaN
    sessions left out; all NaN: NaN)."""
    x = runs[name][key]
    ok = np.isfinite(x)
    out = np.full(x.shape[0], np.nan)
    rows = ok.any(axis=1)
    out[rows] = np.nanmedian(np.where(ok, x, np.nan)[rows], axis=1)
    return out


def fraction_of(runs: Runs, name: str, key: str) -> F64:
    """The share of one participant's sessions whose ``key`` is above 0.5."""
    out: F64 = np.mean(runs[name][key] > 0.5, axis=1)
    return out


def each(per: Callable[[Runs, str], F64], agg: str = "min") -> Statistic:
    """``per`` of every named participant, reduced by the lowest (``min``) or the
    highest (``max``): a rule on the result holds for each of them."""
    def stat(runs: Runs, names: Sequence[str]) -> F64:
        vals = np.stack([per(runs, n) for n in names])
        out: F64 = vals.min(axis=0) if agg == "min" else vals.max(axis=0)
        return out
    return stat


def medians(key: str, agg: str = "min") -> Statistic:
    return each(lambda r, n: median_of(r, n, key), agg)


def fractions(key: str, agg: str = "min") -> Statistic:
    return each(lambda r, n: fraction_of(r, n, key), agg)


def _median_where(key: str, cond: str, want: bool) -> Statistic:
    """The median of ``key`` over the named participants' sessions whose ``cond`` is
    ``want`` (pooled: the sentence is about those sessions; NaN: none)."""
    def stat(runs: Runs, names: Sequence[str]) -> F64:
        x = np.concatenate([runs[n][key] for n in names], axis=1)
        c = np.concatenate([runs[n][cond] for n in names], axis=1) > 0.5
        out = np.full(x.shape[0], np.nan)
        ok = (c == want).any(axis=1)
        out[ok] = np.nanmedian(np.where(c == want, x, np.nan)[ok], axis=1)
        return out
    return stat


def _none_of(key: str) -> Statistic:
    """The median over seeds of how many of the named participants have ``key`` > 0.5
    in that seed's session (the participants' sessions of one seed taken together)."""
    def stat(runs: Runs, names: Sequence[str]) -> F64:
        count = np.sum([runs[n][key] > 0.5 for n in names], axis=0)
        out: F64 = np.median(count, axis=1)
        return out
    return stat


def _paired_lower(key: str) -> Callable[[Runs, Sequence[str]], F64]:
    """The lower end of the 90 % paired-bootstrap interval of mean(first) - mean(second)
    over the same seeds."""
    def stat(runs: Runs, names: Sequence[str]) -> F64:
        a, b = (runs[n][key] for n in names)
        return paired_bootstrap_means(a, b)[1]
    return stat


def _ahead_and_almost(key: str) -> Statistic:
    """S1 ahead of the other (paired lower end > 0) *and* S1 almost learned (median >=
    0.8): the smaller of the lower end and S1's median - 0.8 + AHEAD (>= AHEAD when both
    hold)."""
    def stat(runs: Runs, names: Sequence[str]) -> F64:
        out: F64 = np.minimum(_paired_lower(key)(runs, names),
                              median_of(runs, names[0], key) - ALMOST + AHEAD)
        return out
    return stat


def _equal_after_split(key: str, split: str) -> Statistic:
    """|median(first) - median(second)| of ``key``, where both participants' ka has split
    by then in at least half of their sessions (else +inf: the comparison of two
    learners still at the unsplit ceiling says nothing)."""
    def stat(runs: Runs, names: Sequence[str]) -> F64:
        a, b = (median_of(runs, n, key) for n in names)
        both = np.minimum(*(fraction_of(runs, n, split) for n in names)) >= 0.5
        out: F64 = np.where(both, np.abs(a - b), np.inf)
        return out
    return stat


# --------------------------------------------------------------------------- claims


@dataclass(frozen=True)
class Claim:
    """One sentence of the paper as a check: ``lo <= statistic <= hi``."""

    key: str
    quote: str
    source: str
    participants: tuple[str, ...]
    measure: str
    statistic: Statistic
    lo: float = -np.inf
    hi: float = np.inf
    scale: float = 1.0  # of the statistic, for the margin
    half: Half = "fit"
    #: Persona checks: whether a fit must respect it (False where the check counts what
    #: the teacher did in response to the robot, which the learner moves too).
    binding: bool = True

    @property
    def rule(self) -> str:
        if np.isfinite(self.lo) and np.isfinite(self.hi):
            return f"in [{self.lo:g}, {self.hi:g}]"
        return f">= {self.lo:g}" if np.isfinite(self.lo) else f"<= {self.hi:g}"

    def evaluate(self, runs: Runs, names: Sequence[str] | None = None
                 ) -> tuple[F64, npt.NDArray[np.bool_], F64]:
        """Per parameter set: the statistic, whether the claim holds, and its margin
        (distance inside the rule, negative outside, in units of ``scale``, clipped to
        [-1, 1])."""
        x = self.statistic(runs, self.participants if names is None else names)
        with np.errstate(invalid="ignore"):
            holds = (x >= self.lo) & (x <= self.hi) & np.isfinite(x)
            margin = np.minimum(x - self.lo, self.hi - x) / self.scale
        margin = np.where(np.isfinite(x), np.clip(margin, -1.0, 1.0), -1.0)
        return x, holds, margin


SHORT_YES: Final = ("S2", "S7", "S8", "S11")
SHORT: Final = ("S2", "S6", "S7", "S8", "S11")
MIDDLE_FOUR: Final = ("S3", "S4", "S5", "S10")
MIDDLE: Final = (*MIDDLE_FOUR, "S12")
LONG: Final = ("S1", "S9")

_CLAIMS: Final[tuple[Claim, ...]] = (
    Claim("S1-none-nee-six", "For example, given a Yes-utterance with ka by S1, the robot "
          "responded with no action and a nee utterance six times.", "Sec. III-C", ("S1",),
          "median number of Yes-utterances with ka answered with no motion and nee",
          medians("none_nee_ka_yes"), lo=4.0, hi=8.0, scale=2.0),
    Claim("short-nods", "In the case of four participants who did not make No-utterances, "
          "the robot learned to nod to yo and ka.", "Sec. III-D-1", SHORT_YES,
          "lowest participant median of P(nod) for Yes-utterances with yo and with ka "
          "at the end", each(lambda r, n: np.minimum(median_of(r, n, "nod_yo_yes"),
                                                     median_of(r, n, "nod_ka_yes"))),
          lo=DOES),
    Claim("S8-S11-ne-split", "Regarding ne, the state space reconstruction occurred in 2 of "
          "4 participants (S8 and S11)", "Sec. III-D-1", ("S8", "S11"),
          "lower of S8's and S11's share of sessions with a ne split (motion or speech)",
          fractions("ne_split"), lo=0.5),
    Claim("S2-S7-ne-unsplit", "Regarding ne, the state space reconstruction occurred in 2 "
          "of 4 participants (S8 and S11)", "Sec. III-D-1", ("S2", "S7"),
          "higher of S2's and S7's share of sessions with a ne split", fractions(
              "ne_split", "max"), hi=0.5),
    Claim("short-nee-after-split", "when reconstruction occurred, learning proceeded to "
          "respond nee to Yes-utterances.", "Sec. III-D-1", SHORT_YES,
          "median P(nee | ne, Yes) at the end over the sessions with a ne split",
          _median_where("nee_ne_yes", "ne_split", True), lo=DOES),
    Claim("short-no-nee-unsplit", "Otherwise, regular responses were not learned.",
          "Sec. III-D-1", SHORT_YES,
          "median P(nee | ne, Yes) at the end over the sessions without a ne split",
          _median_where("nee_ne_yes", "ne_split", False), hi=DOES),
    Claim("short-memory", "In the case of these five participants, the robot memorized "
          "each fruit and its name as a corresponding pair, and each fruit and \"looks "
          "tasty\" also as a corresponding pair.", "Sec. III-D-1", SHORT,
          "lowest participant median of the lowest P(consistent) of the four true pairs",
          medians("true_pairs"), lo=DOES),
    Claim("middle-wrong-pairs", "the robot incorrectly memorized the image recognition "
          "result of an apple and the word \"banana\" as a corresponding pair and vice "
          "versa.", "Sec. III-D-2", MIDDLE,
          "lowest participant median of the lower P(consistent) of the two untrue pairs",
          medians("wrong_consistent"), lo=DOES),
    Claim("middle-no-ka-split", "4 out of 5 participants could not perform the state space "
          "reconstruction with action reinforcement learning for the sentence-final "
          "particle ka.", "Sec. III-D-2", MIDDLE_FOUR,
          "median over seeds of how many of S3, S4, S5, S10 had a ka motion split",
          _none_of("ka_split"), hi=0.0, scale=4.0),
    Claim("middle-ka-by-frequency", "Therefore, as a reaction for ka, learning progressed "
          "to do a nod or a head shake according to the frequency of Yes- and "
          "No-utterances. The robot could not learn to nod at Yes-utterances and to shake "
          "its head at No-utterances.", "Sec. III-D-2", MIDDLE_FOUR,
          "lowest participant share of sessions whose ka motion favours the more frequent "
          "label's response (nod for Yes, shake for No) and whose ka_score stays below "
          "0.9", fractions("ka_by_frequency"), lo=0.5),
    Claim("S12-all-split", "for Participant S12, the robot succeeded in performing the "
          "state space reconstruction for all the final particles in both the action "
          "reinforcement learning and speech reinforcement learning.", "Sec. III-D-2",
          ("S12",), "share of sessions with all six splits", fractions("all_split"),
          lo=0.5),
    Claim("S12-ka-68", "However, learning of appropriate responses to Yes-utterances and "
          "No-utterances with the particle ka did not advance as shown in Fig. 8.",
          "Sec. III-D-2, Fig. 8", ("S12",), "median ka_score at turn 68",
          medians("ka@68"), hi=LEARNED - 1e-9),
    Claim("long-all-particles", "They succeeded in letting the robot learn all "
          "sentence-final particles and content words almost correctly.", "Sec. III-D-3",
          LONG, "lowest participant median of the lowest of P(nod | yo, ne, ka "
          "Yes-state), P(nee | ne Yes-state), P(shake | ka No-state), P(consistent) of "
          "the true pairs and P(inconsistent) of the untrue pairs", medians(
              "all_particles_words"), lo=ALMOST),
    Claim("long-not-banana", "eventually they let the robot learn correctly that an apple "
          "is NOT a \"banana\" etc.", "Sec. III-D-3", LONG,
          "lowest participant median of the lower P(inconsistent) of the two untrue "
          "pairs", medians("wrong_inconsistent"), lo=DOES),
    Claim("S1-ka-94", "Fig. 9 demonstrates that the robot completely learned the actions "
          "for the sentence-final particle ka.", "Sec. III-D-3, Fig. 9", ("S1",),
          "median ka_score at turn 94", medians("ka@94"), lo=LEARNED),
    Claim("S1-ka-68", "Learning was almost completed even at the point of 68 utterances",
          "Sec. III-D-3, Fig. 9", ("S1",), "median ka_score at turn 68",
          medians("ka@68"), lo=ALMOST),
    Claim("S1-ahead-S12", "Learning was almost completed even at the point of 68 "
          "utterances at which S12 in the middle duration group could not complete "
          "learning (cf. Fig. 8).", "Sec. III-D-3", ("S1", "S12"),
          "the smaller of: the lower end of the 90 % paired-bootstrap interval of mean "
          "ka_score@68, S1 - S12; S1's median ka_score@68 - 0.8 (both > 0)",
          _ahead_and_almost("ka@68"), lo=AHEAD),
    Claim("S1-ahead-S9", "The other participant S9 did not tighten the evaluation on the "
          "way. Learning thus was relatively slow (Fig. 10).", "Sec. III-D-3, Figs. 9-10",
          ("S1", "S9"), "lower end of the 90 % paired-bootstrap interval of mean "
          "ka_score@68, S1 - S9 (> 0)", _paired_lower("ka@68"), lo=AHEAD),
    Claim("S9-like-S12", "Looking at the point of 68 utterances where S12 finished the "
          "interaction, we can see that the progress of learning of S9 and S12 was roughly "
          "equal.", "Sec. III-D-3", ("S9", "S12"),
          "|median ka_score@68 of S9 - of S12|, where both ka states split by turn 68 in "
          "at least half of the sessions (else inf)",
          _equal_after_split("ka@68", "ka_split@68"), hi=ROUGHLY),
    Claim("S9-ka-105", "However, S9 succeeded in learning because the interaction was "
          "continued for a sufficiently long time.", "Sec. III-D-3, Fig. 10", ("S9",),
          "median ka_score at turn 105", medians("ka@105"), lo=LEARNED),
)

#: Every claim with its half: by the order in the paper, alternately fit and held-out.
CLAIMS: Final[tuple[Claim, ...]] = tuple(
    Claim(**{**c.__dict__, "half": "fit" if i % 2 == 0 else "held-out"})
    for i, c in enumerate(_CLAIMS))
