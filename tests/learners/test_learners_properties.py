"""Properties of both learners over random valid input streams (hypothesis)."""

from __future__ import annotations

import copy
import math
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dalog.events import Decision, Event, QSnapshot, SessionEnd, SessionStart, is_input
from dalog.learners import get, make_start
from dalog.reduce.fold import derive, derive_with_report, fold
from dalog.world import label

from scripted import (
    WORLD,
    correct_perception,
    correct_utterance,
    perception,
    reward,
    utterance,
)

SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


@st.composite
def params_for(draw: st.DrawFn, learner: str) -> dict[str, Any]:
    """Valid parameters; small thresholds now and then so that splits happen."""
    p: dict[str, Any] = {}
    if draw(st.booleans()):
        p["alpha"] = draw(st.floats(0.01, 1.0))
        p["tau"] = draw(st.floats(0.02, 2.0))
        p["q_init"] = draw(st.sampled_from([0.0, -0.5, 0.3]))
    if learner == "switching":
        p["recall_threshold"] = draw(st.floats(0.05, 0.95))
        p["memory_update"] = draw(st.sampled_from(["always", "memorize_only"]))
    else:
        p["split_threshold"] = draw(st.sampled_from([0.8, 0.3, 0.45, 0.6]))
        p["split_init"] = draw(st.sampled_from(["copy", "zero"]))
        p["consistency"] = draw(st.sampled_from(["sample", "greedy"]))
        p["memory_update"] = draw(st.sampled_from(["target", "both"]))
    return p


@st.composite
def input_streams(draw: st.DrawFn, learner: str | None = None) -> list[Event]:
    """A SessionStart and a valid sequence of turns (random objects, words, particles,
    rewards, occasional corrections, sometimes a SessionEnd). Seqs are placeholders."""
    name = learner or draw(st.sampled_from(["switching", "stepwise"]))
    seed = draw(st.integers(0, 2**53 - 1))
    events: list[Event] = [make_start(name, draw(params_for(name)), seed, None, "hyp")]
    objects, words, particles = WORLD.objects, WORLD.words, WORLD.particles
    n = draw(st.integers(0, 40))
    for t in range(1, n + 1):
        obj = draw(st.sampled_from(objects))
        events.append(perception(t, obj))
        if draw(st.integers(0, 14)) == 0:
            obj = draw(st.sampled_from(objects))
            events.append(correct_perception(t, obj))
        word, particle = draw(st.sampled_from(words)), draw(st.sampled_from(particles))
        events.append(utterance(t, obj, word, particle))
        for _ in range(draw(st.integers(0, 9)) // 8):  # ~1 in 5 turns
            if draw(st.booleans()):
                obj = draw(st.sampled_from(objects))
                events.append(correct_perception(t, obj, word))
            else:
                word, particle = draw(st.sampled_from(words)), draw(st.sampled_from(particles))
                events.append(correct_utterance(t, obj, word, particle))
        events.append(reward(t, draw(st.sampled_from([1, -1]))))
        assert label(WORLD, obj, word) in ("yes", "no")
    if draw(st.booleans()):
        events.append(SessionEnd(seq=0, turn=n, reason="completed", turns=n))
    return events


def _start(events: list[Event]) -> SessionStart:
    s = events[0]
    assert isinstance(s, SessionStart)
    return s


@SETTINGS
@given(input_streams())
def test_probabilities_of_every_state_sum_to_one(stream: list[Event]) -> None:
    for ev in derive(stream):
        if isinstance(ev, Decision):
            for bc in ev.blocks.values():
                assert math.isclose(sum(bc.probabilities.values()), 1.0, abs_tol=1e-12)
                assert 0.0 <= bc.draw < 1.0
        elif isinstance(ev, QSnapshot):
            for row in ev.states.values():
                assert math.isclose(sum(v.p for v in row.values()), 1.0, abs_tol=1e-12)
                assert all(type(v.q) is float and math.isfinite(v.q) for v in row.values())


@SETTINGS
@given(input_streams())
def test_identical_inputs_and_seed_give_identical_derived_events(stream: list[Event]) -> None:
    assert list(derive(stream)) == list(derive(copy.deepcopy(stream)))


@SETTINGS
@given(input_streams())
def test_fold_equals_stepping_one_event_at_a_time_and_never_mutates_state(
        stream: list[Event]) -> None:
    rec = list(derive(stream))
    start = _start(rec)
    inputs = [e for e in rec[1:] if is_input(e)]
    lrn = get(start.learner)
    state = lrn.init(start)
    stepped: list[Event] = []
    for ev in inputs:
        before, h = copy.deepcopy(state), hash(state)
        new, derived = lrn.step(state, ev)
        assert state == before and hash(state) == h  # the input state is untouched
        stepped.extend(derived)
        state = new
    assert fold(start, inputs) == stepped == [e for e in rec if not is_input(e)]


@SETTINGS
@given(input_streams())
def test_forced_replay_with_same_params_reproduces_run_with_zero_divergences(
        stream: list[Event]) -> None:
    rec = list(derive(stream))
    out, report = derive_with_report(rec, forced=True)
    assert out == rec
    assert report.count == 0


@SETTINGS
@given(input_streams(), st.data())
def test_forced_replay_with_other_params_keeps_every_recorded_choice(
        stream: list[Event], data: st.DataObject) -> None:
    rec = list(derive(stream))
    start = _start(rec)
    other = data.draw(params_for(start.learner))
    out, _ = derive_with_report(rec, forced=True, params=other)
    old = [e for e in rec if isinstance(e, Decision)]
    new = [e for e in out if isinstance(e, Decision)]
    hidden = "process" if start.learner == "switching" else "memory"
    assert [(d.turn, d.attempt, d.motion, d.speech, d.belief, d.blocks[hidden].action)
            for d in old] == [
        (d.turn, d.attempt, d.motion, d.speech, d.belief, d.blocks[hidden].action)
        for d in new]
