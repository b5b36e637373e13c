"""Simulated sessions reduced to the numbers the paper's results are checked against.

:func:`measures` turns one persona's :class:`~dalog.teachers.batch.ClosedLoopResult` into
per-session numbers (arrays (P parameter sets, S seeds)):

* switching learner (Experiment 1): the six Table II probabilities at the end;
* stepwise learner (Experiment 2): how far ka is learned at turns 68, 94, 105 and at the
  end (``ka@<turn>``, ``ka``), which states split, nee, nods, the memory of true and
  untrue pairs, the robot's answers of no motion with *nee* to Yes-utterances with ka
  (from the per-turn trace), whether the ka motion follows the more frequent label;
* both: what the teacher did (``teacher.*``: No-utterances, where they fall, the ne walk
  of Fig. 3(a), tightenings), for the persona checks.
"""

from __future__ import annotations

from typing import Final

import numpy as np
import numpy.typing as npt

from dalog.teachers.batch import ClosedLoopResult
from dalog.teachers.persona import TABLE2_CELLS
from dalog.teachers.rules import MOTIONS, SPEECHES
from dalog.teachers.schedule import Schedule, schedule

F64 = npt.NDArray[np.float64]

#: Turns at which Sec. III-D compares S1, S9 and S12 (and S1's and S9's ends).
CHECKPOINTS: Final = (68, 94, 105)
TRUE_PAIRS: Final = ("apple_apple", "banana_banana", "apple_tasty", "banana_tasty")
WRONG_PAIRS: Final = ("apple_banana", "banana_apple")
#: Fig. 3(a): the ne walk just before the first No-utterance with ne (turn 44).
FIG3A_TURN: Final = 43
#: The one tightening the paper describes (S1, Sec. III-C).
DOCUMENTED_TIGHTENING: Final = ("yes", "ka", "none", "nee")


def _ka_score(res: ClosedLoopResult, at: int | None) -> F64:
    return np.minimum(res.used("motion", "ka", "yes", "nod", at),
                      res.used("motion", "ka", "no", "shake", at))


def teacher_measures(res: ClosedLoopResult, sch: Schedule) -> dict[str, F64]:
    """What the persona's schedule ``sch`` and tightenings did, per session (P, S)."""
    shape = (res.params.size, len(res.seeds))
    turns = res.persona.turns
    no = sch.no
    ne = sch.particle == res.world.particles.index("ne") if "ne" in res.world.particles \
        else np.zeros_like(no)
    third = max(1, turns // 3)
    t = np.arange(1, turns + 1)
    first = np.where(no.any(axis=1), np.argmax(no, axis=1) + 1, turns + 1)
    walk = np.where(ne & ~no, 1, np.where(ne & no, -1, 0))[:, :FIG3A_TURN].sum(axis=1)
    out = {
        "teacher.no_total": no.sum(axis=1).astype(np.float64),
        "teacher.first_no": first.astype(np.float64),
        "teacher.first_no_share": first / turns,
        "teacher.late_minus_early": (no[:, third:].mean(axis=1) if turns > third
                                     else np.zeros(len(res.seeds)))
        - no[:, :third].mean(axis=1),
        "teacher.ne_walk@43": walk.astype(np.float64),
        "teacher.ne_no_before_44": (ne & no & (t <= FIG3A_TURN)).any(axis=1)
        .astype(np.float64),
    }
    # S1's documented tightening (Sec. III-C): + for no motion with nee to a Yes-utterance
    # with ka, then -; its count of + (-1: the persona has no such tightening)
    after = [t.after for t in res.persona.tightenings
             if t.situation() == DOCUMENTED_TIGHTENING]
    out["teacher.documented_after"] = np.full(len(res.seeds), float(after[0] if after else -1))
    full = {k: np.broadcast_to(v, shape).copy() for k, v in out.items()}
    if "tightened" in res.arrays:
        full["teacher.tightenings"] = (res.arrays["tightened"] >= 0).sum(axis=-1).astype(
            np.float64)
    return full


def _none_nee_ka_yes(res: ClosedLoopResult, sch: Schedule) -> F64:
    """Per session: the Yes-utterances with ka answered with no motion and nee."""
    if "trace_motion" not in res.arrays:
        return np.full((res.params.size, len(res.seeds)), np.nan)
    ka = (sch.particle == res.world.particles.index("ka")) & ~sch.no  # (S, T)
    motion = res.arrays["trace_motion"].reshape(res.params.size, len(res.seeds), -1)
    speech = res.arrays["trace_speech"].reshape(res.params.size, len(res.seeds), -1)
    hit = (motion == MOTIONS.index("none")) & (speech == SPEECHES.index("nee")) & ka[None]
    out: F64 = hit.sum(axis=-1).astype(np.float64)
    return out


def measures(res: ClosedLoopResult) -> dict[str, F64]:
    """The numbers the checks read, per session (P, S) (see the module doc)."""
    if res.learner == "switching":
        return {**{cell: res.prob(b, p, a) for cell, (b, p, a) in TABLE2_CELLS.items()},
                **teacher_measures(res, schedule(res.persona, res.world, res.seeds))}
    out: dict[str, F64] = {f"ka@{t}": _ka_score(res, t) for t in CHECKPOINTS}
    out["ka"] = _ka_score(res, None)
    split = {(b, p): res.split(b, p) for b in ("motion", "speech") for p in ("yo", "ne", "ka")}
    out["ne_split"] = (split["motion", "ne"] | split["speech", "ne"]).astype(np.float64)
    out["ka_split"] = split["motion", "ka"].astype(np.float64)
    out["ka_split@68"] = res.split("motion", "ka", 68).astype(np.float64)
    out["all_split"] = np.logical_and.reduce(list(split.values())).astype(np.float64)
    out["nee_ne_yes"] = res.used("speech", "ne", "yes", "nee")
    for p in ("yo", "ne", "ka"):
        out[f"nod_{p}_yes"] = res.used("motion", p, "yes", "nod")
    shake_ka_no = res.used("motion", "ka", "no", "shake")
    out["true_pairs"] = np.min([res.prob("memory", k, "consistent") for k in TRUE_PAIRS], 0)
    out["wrong_consistent"] = np.min(
        [res.prob("memory", k, "consistent") for k in WRONG_PAIRS], axis=0)
    out["wrong_inconsistent"] = np.min(
        [res.prob("memory", k, "inconsistent") for k in WRONG_PAIRS], axis=0)
    out["all_particles_words"] = np.min(
        [out["nod_yo_yes"], out["nod_ne_yes"], out["nee_ne_yes"], out["nod_ka_yes"],
         shake_ka_no, out["true_pairs"], out["wrong_inconsistent"]], axis=0)
    # the ka motion (of the state a Yes-question uses) favours the response to the more
    # frequent label of the persona's ka utterances, and ka is not learned
    ka = res.persona.counts.get("ka")
    nod = res.used("motion", "ka", "yes", "nod")
    shake = res.used("motion", "ka", "yes", "shake")
    lean = np.sign(nod - shake)
    want = 0 if ka is None else int(np.sign(ka.yes - ka.no))
    out["ka_by_frequency"] = ((lean == want) & (want != 0)
                              & (out["ka"] < 0.9)).astype(np.float64)
    sch = schedule(res.persona, res.world, res.seeds)  # once for both
    out["none_nee_ka_yes"] = _none_nee_ka_yes(res, sch)
    out |= teacher_measures(res, sch)
    return out
