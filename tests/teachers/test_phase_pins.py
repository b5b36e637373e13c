"""Pinned particle counts per phase (Fig. 3(a): P2's first 43 turns hold 16 utterances
with ne): exact in every session, the session's counts kept, bad pins refused."""

from __future__ import annotations

from typing import Any

import msgspec
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dalog.errors import ParameterError
from dalog.teachers.persona import builtin_personas, validate_persona, with_overrides
from dalog.teachers.schedule import schedule
from dalog.world import default_world

W = default_world()
P2 = builtin_personas()["P2"]
NE = W.particles.index("ne")


def test_p2_has_its_fig3a_walk_in_every_session() -> None:
    s = schedule(P2, W, np.arange(300))
    ne = s.particle == NE
    assert (ne[:, :43].sum(axis=1) == 16).all()  # 16 utterances with ne in turns 1-43
    assert not (ne & s.no)[:, :43].any()  # none of them a No-utterance: the walk is 16
    totals = np.stack([(s.particle == i).sum(axis=1) for i in range(3)], axis=1)
    want = [P2.counts[p].yes + P2.counts[p].no for p in W.particles]
    assert (totals == want).all()
    assert (s.no.sum(axis=1) == P2.no_total()).all()


def test_without_pins_the_first_phase_holds_about_the_session_share_of_ne() -> None:
    """The control: the same persona without the pin has no fixed count there."""
    free = with_overrides(P2, {"phases": [{"at": ph.at, "no_weight": ph.no_weight}
                                          for ph in P2.phases]})
    counts = (schedule(free, W, np.arange(300)).particle[:, :43] == NE).sum(axis=1)
    assert counts.std() > 1 and abs(counts.mean() - 43 * 90 / 148) < 1.5


def _with_pin(phases: list[dict[str, Any]]) -> dict[str, Any]:
    return {"phases": phases}


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 43), st.integers(0, 20), st.integers(0, 2**32))
def test_any_feasible_pin_is_exact_in_every_session(ne: int, yo: int, seed: int) -> None:
    # feasible: the 43 turns less the pins must be fillable by ka's 37 (and the rest)
    pins = {"ne": ne, "yo": max(min(yo, 43 - ne, 21), 6 - ne)}
    p = with_overrides(P2, _with_pin([{"at": 0.0, "no_weight": 0.0, "particles": pins},
                                      *msgspec.to_builtins(P2.phases[1:])]))
    s = schedule(p, W, [seed, seed + 1])
    for name, n in pins.items():
        assert ((s.particle[:, :43] == W.particles.index(name)).sum(axis=1) == n).all()
    assert (s.no.sum(axis=1) == P2.no_total()).all()


def test_same_seed_same_schedule_with_pins() -> None:
    a, b = schedule(P2, W, [7, 8]), schedule(P2, W, [7, 8])
    assert (a.particle == b.particle).all() and (a.no == b.no).all()
    assert (schedule(P2, W, [9]).particle != a.particle[:1]).any()


@pytest.mark.parametrize(("pins", "message"), [
    ({"ne": 91}, "pin 91 utterances with ne but counts hold 90"),
    ({"ne": 40, "yo": 10}, "pin 50 utterances in 43 turns"),
    ({"ne": 0, "yo": 0}, "leave 43 turns that the other particles' 37 utterances cannot "
                         "fill"),
    ({"zz": 1}, "names a particle the counts do not have"),
])
def test_a_bad_pin_is_refused_naming_the_field(pins: dict[str, int], message: str) -> None:
    phases = [{"at": 0.0, "no_weight": 0.0, "particles": pins},
              *msgspec.to_builtins(P2.phases[1:])]
    with pytest.raises(ParameterError, match=message) as info:
        with_overrides(P2, {"phases": phases})
    assert "field 'phases" in str(info.value)
    assert validate_persona(P2) == P2
