"""Every claim of the paper, on constructed outcomes: one where it must hold and one where
it must fail (the failing ones include the lax readings the checks used to accept)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pytest

from dalog.replication import claims as cl
from dalog.replication.persona_checks import PERSONA_CHECKS

S = 10


def m(value: float) -> np.ndarray:
    """Every one of S sessions at ``value``."""
    return np.full((1, S), float(value))


def frac(share: float, offset: int = 0) -> np.ndarray:
    """round(share * S) sessions at 1 (starting at ``offset``, cyclically), others 0."""
    x = np.zeros((1, S))
    k = round(share * S)
    x[0, [(offset + i) % S for i in range(k)]] = 1.0
    return x


def every(names: tuple[str, ...], **measures: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    return {n: dict(measures) for n in names}


def merge(*parts: Mapping[str, Mapping[str, np.ndarray]]) -> dict[str, dict[str, np.ndarray]]:
    out: dict[str, dict[str, np.ndarray]] = {}
    for part in parts:
        for n, ms in part.items():
            out.setdefault(n, {}).update(ms)
    return out


SY, SH, MF, MI, LO = cl.SHORT_YES, cl.SHORT, cl.MIDDLE_FOUR, cl.MIDDLE, cl.LONG
split_half = np.asarray([[1.0] * 5 + [0.0] * 5])

#: claim -> (outcomes where it holds, outcomes where it fails)
CASES: dict[str, tuple[dict[str, dict[str, np.ndarray]], dict[str, dict[str, np.ndarray]]]] = {
    "S1-none-nee-six": ({"S1": {"none_nee_ka_yes": m(6)}}, {"S1": {"none_nee_ka_yes": m(2)}}),
    "short-nods": (every(SY, nod_yo_yes=m(0.7), nod_ka_yes=m(0.8)),
                   merge(every(SY, nod_yo_yes=m(0.7), nod_ka_yes=m(0.8)),
                         {"S8": {"nod_ka_yes": m(0.3)}})),
    "S8-S11-ne-split": (every(("S8", "S11"), ne_split=frac(0.6)),
                        {"S8": {"ne_split": frac(0.9)}, "S11": {"ne_split": frac(0.2)}}),
    "S2-S7-ne-unsplit": (every(("S2", "S7"), ne_split=frac(0.2)),
                         {"S2": {"ne_split": frac(0.1)}, "S7": {"ne_split": frac(0.8)}}),
    "short-nee-after-split": (
        every(SY, ne_split=split_half, nee_ne_yes=np.asarray([[0.8] * 5 + [0.1] * 5])),
        every(SY, ne_split=split_half, nee_ne_yes=np.asarray([[0.2] * 5 + [0.9] * 5]))),
    # P(nee) 0.83 without a split: "regular responses were not learned" does not hold
    "short-no-nee-unsplit": (
        every(SY, ne_split=split_half, nee_ne_yes=np.asarray([[0.9] * 5 + [0.3] * 5])),
        every(SY, ne_split=split_half, nee_ne_yes=np.asarray([[0.9] * 5 + [0.83] * 5]))),
    "short-memory": (every(SH, true_pairs=m(0.7)),
                     merge(every(SH, true_pairs=m(0.9)), {"S6": {"true_pairs": m(0.3)}})),
    "middle-wrong-pairs": (every(MI, wrong_consistent=m(0.7)),
                           merge(every(MI, wrong_consistent=m(0.9)),
                                 {"S12": {"wrong_consistent": m(0.2)}})),
    # each of the four splitting in 30 % of its sessions: one of them splits in most seeds
    "middle-no-ka-split": (every(MF, ka_split=frac(0.0)),
                           {n: {"ka_split": frac(0.3, 3 * i)} for i, n in enumerate(MF)}),
    "middle-ka-by-frequency": (every(MF, ka_by_frequency=frac(0.8)),
                               merge(every(MF, ka_by_frequency=frac(0.8)),
                                     {"S5": {"ka_by_frequency": frac(0.2)}})),
    "S12-all-split": ({"S12": {"all_split": frac(0.6)}}, {"S12": {"all_split": frac(0.4)}}),
    "S12-ka-68": ({"S12": {"ka@68": m(0.5)}}, {"S12": {"ka@68": m(0.95)}}),
    "long-all-particles": (every(LO, all_particles_words=m(0.85)),
                           {"S1": {"all_particles_words": m(0.9)},
                            "S9": {"all_particles_words": m(0.6)}}),
    "long-not-banana": (every(LO, wrong_inconsistent=m(0.7)),
                        every(LO, wrong_inconsistent=m(0.3))),
    "S1-ka-94": ({"S1": {"ka@94": m(0.92)}}, {"S1": {"ka@94": m(0.357)}}),
    "S1-ka-68": ({"S1": {"ka@68": m(0.85)}}, {"S1": {"ka@68": m(0.5)}}),
    # S1 ahead of S12 at 0.26: "almost completed" does not hold
    "S1-ahead-S12": ({"S1": {"ka@68": m(0.85)}, "S12": {"ka@68": m(0.3)}},
                     {"S1": {"ka@68": m(0.26)}, "S12": {"ka@68": m(0.1)}}),
    "S1-ahead-S9": ({"S1": {"ka@68": m(0.85)}, "S9": {"ka@68": m(0.3)}},
                    {"S1": {"ka@68": m(0.3)}, "S9": {"ka@68": m(0.3)}}),
    # both at the unsplit floor: "roughly equal" says nothing and does not hold
    "S9-like-S12": (every(("S9", "S12"), **{"ka@68": m(0.6), "ka_split@68": m(1)}),
                    every(("S9", "S12"), **{"ka@68": m(0.2), "ka_split@68": m(0)})),
    "S9-ka-105": ({"S9": {"ka@105": m(0.95)}}, {"S9": {"ka@105": m(0.438)}}),
}

PERSONA_CASES: dict[str, tuple[dict[str, dict[str, np.ndarray]],
                               dict[str, dict[str, np.ndarray]]]] = {
    "P2-fig3a-walk": ({"P2": {"teacher.ne_walk@43": m(16)}},
                      {"P2": {"teacher.ne_walk@43": m(27)}}),
    "P2-fig3a-no-ne-first": ({"P2": {"teacher.ne_no_before_44": m(0)}},
                             {"P2": {"teacher.ne_no_before_44": frac(0.1)}}),
    "short-yes-only": (every(SY, **{"teacher.no_total": m(0)}),
                       merge(every(SY, **{"teacher.no_total": m(0)}),
                             {"S7": {"teacher.no_total": m(1)}})),
    "S6-one-no": ({"S6": {"teacher.no_total": m(1)}}, {"S6": {"teacher.no_total": m(0)}}),
    "S12-sixteen": ({"S12": {"teacher.no_total": m(16)}},
                    {"S12": {"teacher.no_total": m(15)}}),
    "middle-fewer-than-S12": (every(MF, **{"teacher.no_total": m(11)}),
                              every(MF, **{"teacher.no_total": m(16)})),
    "middle-no-from-beginning": (every(MI, **{"teacher.first_no_share": m(0.05)}),
                                 merge(every(MI, **{"teacher.first_no_share": m(0.05)}),
                                       {"S12": {"teacher.first_no_share": m(0.125)}})),
    "long-no-from-beginning": (every(LO, **{"teacher.first_no_share": m(0.02)}),
                               {"S1": {"teacher.first_no_share": m(0.6)},
                                "S9": {"teacher.first_no_share": m(0.01)}}),
    "S1-S12-yes-early": (every(("S1", "S12"), **{"teacher.late_minus_early": m(0.2)}),
                         {"S1": {"teacher.late_minus_early": m(0.2)},
                          "S12": {"teacher.late_minus_early": m(0.0)}}),
    "tightening-seen": (every(("S1", "S3", "S4", "S7", "S11"),
                              **{"teacher.tightenings": m(1)}),
                        merge(every(("S1", "S3", "S4", "S7", "S11"),
                                    **{"teacher.tightenings": m(1)}),
                              {"S7": {"teacher.tightenings": frac(0.1)}})),
    "tightening-not-others": (every(("S2", "S5", "S6", "S8", "S9", "S10", "S12"),
                                    **{"teacher.tightenings": m(0)}),
                              merge(every(("S2", "S5", "S6", "S8", "S9", "S10", "S12"),
                                          **{"teacher.tightenings": m(0)}),
                                    {"S9": {"teacher.tightenings": m(1)}})),
    "S1-documented-tightening": ({"S1": {"teacher.documented_after": m(3)}},
                                 {"S1": {"teacher.documented_after": m(-1)}}),
    "S1-four-tightenings": ({"S1": {"teacher.tightenings": m(4)}},
                            {"S1": {"teacher.tightenings": m(2)}}),
}

ALL = {c.key: c for c in (*cl.CLAIMS, *PERSONA_CHECKS)}


def test_every_claim_and_persona_check_has_both_cases() -> None:
    assert set(CASES) == {c.key for c in cl.CLAIMS}
    assert set(PERSONA_CASES) == {c.key for c in PERSONA_CHECKS}
    assert len(ALL) == len(cl.CLAIMS) + len(PERSONA_CHECKS)  # keys are unique


@pytest.mark.parametrize("key", [*CASES, *PERSONA_CASES])
def test_a_claim_holds_where_the_sentence_is_true_and_fails_where_it_is_not(key: str) -> None:
    good, bad = {**CASES, **PERSONA_CASES}[key]
    claim = ALL[key]
    value, holds, margin = claim.evaluate(good)
    assert holds[0], (key, value)
    assert margin[0] >= 0
    value, holds, margin = claim.evaluate(bad)
    assert not holds[0], (key, value)
    assert margin[0] < 0 or not np.isfinite(value[0])


def test_the_halves_alternate_in_the_order_of_the_paper() -> None:
    assert [c.half for c in cl.CLAIMS] == ["fit", "held-out"] * (len(cl.CLAIMS) // 2) + (
        ["fit"] if len(cl.CLAIMS) % 2 else [])
    assert sum(c.half == "fit" for c in cl.CLAIMS) == 10


def test_every_claim_quotes_a_sentence_and_names_its_section() -> None:
    for c in (*cl.CLAIMS, *PERSONA_CHECKS):
        assert len(c.quote.split()) >= 5 and c.source.startswith("Sec. "), c.key


def test_a_claim_about_named_participants_is_checked_on_each_of_them() -> None:
    """S8 splits always, S11 never: pooled they would split half the time."""
    claim = ALL["S8-S11-ne-split"]
    runs = {"S8": {"ne_split": frac(1.0)}, "S11": {"ne_split": frac(0.0)}}
    value, holds, _ = claim.evaluate(runs)
    assert value[0] == 0.0 and not holds[0]
