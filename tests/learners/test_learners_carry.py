"""Every reward's update is carried into the next turn, checked against an independent
tabular model of eq. (1) (not against the learner itself).

Protects: the state a learner returns after a reward holds that reward's update of every
block it learns (stepwise: motion and speech; switching: process and speech), so that the
next turn's table starts from it. A learner that updated its snapshot but returned the old
table (the state update losing ``speech=``) would still emit a right snapshot for each
single reward, and every test that reads one reward's snapshot would pass; here the second
reward on the same state shows it: q = 1 - (1 - alpha)^2 after two rewards of +1 from 0.
"""

from __future__ import annotations

from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dalog.events import Decision, QSnapshot
from dalog.learners import get

from scripted import perception, reward, start, utterance

#: Blocks whose table is eq. (1) on the chosen action alone, per learner (the memory
#: blocks learn other targets: docs/MODEL.md).
BLOCKS = {"stepwise": ("motion", "speech"), "switching": ("process", "speech")}
#: Parameters under which no state splits (a near-uniform softmax stays below 0.9), so
#: every state key is the particle's for the whole session.
NO_SPLIT = {"stepwise": {"tau": 2.0, "split_threshold": 0.9}, "switching": {}}


def _session(learner: str, alpha: float, turns: list[tuple[str, str, str, int]]
             ) -> list[tuple[Decision, int, dict[str, QSnapshot]]]:
    """Each turn's decision, its reward and the snapshots that followed it."""
    lrn = get(learner)
    state: Any = lrn.init(start(learner, seed=5, alpha=alpha, **NO_SPLIT[learner]))
    out = []
    for t, (obj, word, particle, r) in enumerate(turns, start=1):
        state, _ = lrn.step(state, perception(t, obj, 10 * t))
        state, (d,) = lrn.step(state, utterance(t, obj, word, particle, 10 * t + 1))
        assert isinstance(d, Decision)
        state, derived = lrn.step(state, reward(t, r, 10 * t + 3))
        snaps = {e.block: e for e in derived if isinstance(e, QSnapshot)}
        out.append((d, r, snaps))
    return out


def _check_against_model(learner: str, alpha: float,
                         turns: list[tuple[str, str, str, int]]) -> None:
    model: dict[tuple[str, str, str], float] = {}  # (block, state, action) -> q, from 0
    for d, r, snaps in _session(learner, alpha, turns):
        for block in BLOCKS[learner]:
            choice = d.blocks[block]
            key = (block, choice.state, choice.action)
            q = model.get(key, 0.0)
            model[key] = q + alpha * (r - q)
        for (block, state, action), q in model.items():
            got = snaps[block].states[state][action].q
            assert got == pytest.approx(q, rel=1e-12, abs=1e-15), (
                f"{learner} {block} {state}/{action} after turn {d.turn}")


@pytest.mark.parametrize("learner", ["stepwise", "switching"])
def test_two_rewards_on_one_particle_compound(learner: str) -> None:
    """Two +1 rewards on the same particle and the same speech: q = 1 - (1 - alpha)^2."""
    alpha = 0.1
    session = _session(learner, alpha, [("apple", "apple", "yo", 1)] * 6)
    by_action: dict[str, list[int]] = {}
    for i, (d, _, _) in enumerate(session):
        by_action.setdefault(d.speech, []).append(i)
    action, (first, second, *_) = next((a, ix) for a, ix in by_action.items() if len(ix) >= 2)
    snaps = session[second][2]["speech"].states["yo"]
    assert session[first][2]["speech"].states["yo"][action].q == pytest.approx(alpha)
    assert snaps[action].q == pytest.approx(1 - (1 - alpha) ** 2)


TURN = st.tuples(st.sampled_from(["apple", "banana"]),
                 st.sampled_from(["apple", "banana", "tasty"]),
                 st.sampled_from(["yo", "ne", "ka"]), st.sampled_from([1, -1]))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(learner=st.sampled_from(["stepwise", "switching"]),
       alpha=st.sampled_from([0.1, 0.3, 0.7]),
       turns=st.lists(TURN, min_size=2, max_size=12))
def test_every_snapshot_equals_a_tabular_model_of_all_rewards_so_far(
        learner: str, alpha: float, turns: list[tuple[str, str, str, int]]) -> None:
    _check_against_model(learner, alpha, turns)


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_a_split_state_is_in_every_later_snapshot_of_its_block(seed: int) -> None:
    """Stepwise: once a state has split, every later snapshot of that block shows both
    children (the split rows carried in the state, not only in the splitting reward's
    snapshot)."""
    from dalog.events import StateSplit

    from scripted import NoWithYoTeacher, run_closed_loop

    events, _ = run_closed_loop("stepwise", NoWithYoTeacher(no_rate=0.5), seed, 80,
                                {"split_threshold": 0.4})
    splits = [e for e in events if isinstance(e, StateSplit)]
    assert {s.block for s in splits} == {"motion", "speech"}  # both blocks split here
    for split in splits:
        later = [e for e in events if isinstance(e, QSnapshot) and e.block == split.block
                 and e.turn > split.turn]
        assert later, f"no snapshot after the {split.block} split at turn {split.turn}"
        for snap in later:
            assert set(split.children) <= set(snap.states), (split, snap.turn)
