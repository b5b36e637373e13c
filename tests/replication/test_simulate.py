"""Closed-loop simulation: stream shape, determinism, self-verification, paper behaviour."""

from __future__ import annotations

import itertools
import statistics
from collections.abc import Sequence

import numpy as np
import pytest

from dalog.events import (
    Correction,
    Decision,
    Event,
    Perception,
    QSnapshot,
    Reward,
    SessionEnd,
    SessionStart,
    Utterance,
    is_input,
)
from dalog.replication.simulate import EPOCH_NS, TimedEvent, events_of, simulate
from dalog.teachers import example_personas, load_persona
from dalog.teachers.batch import simulate_batch
from dalog.world import default_world, label
from dalog.world.lexicon import Parse, parse

WORLD = default_world()
LEARNERS = ("stepwise", "switching")


def _split(stream: Sequence[TimedEvent]) -> tuple[SessionStart, list[Event], list[Event]]:
    events = events_of(list(stream))
    start = events[0]
    assert isinstance(start, SessionStart)
    return start, [e for e in events[1:] if is_input(e)], [e for e in events if not is_input(e)]


# --------------------------------------------------------------------------- shape


@pytest.mark.parametrize("learner", LEARNERS)
def test_same_seed_same_stream(learner: str) -> None:
    a = simulate("staged", learner, seed=9, turns=60)
    b = simulate("staged", learner, seed=9, turns=60)
    assert a == b
    c = simulate("staged", learner, seed=10, turns=60)
    assert events_of(a) != events_of(c)


@pytest.mark.parametrize("learner", LEARNERS)
@pytest.mark.parametrize("name", [*example_personas(), "P11", "S12"])
def test_stream_follows_the_contracts(learner: str, name: str) -> None:
    stream = simulate(name, learner, seed=3)
    persona = load_persona(name)
    events = events_of(stream)
    assert [e.seq for e in events] == list(range(len(events)))
    times = [t for _, t in stream]
    assert times == sorted(times) and times[0] >= EPOCH_NS
    start = events[0]
    assert isinstance(start, SessionStart) and start.learner == learner and start.seed == 3
    assert start.metadata["teacher"] == persona.name and start.metadata["simulated"] is True
    assert start.metadata["teacher_params"]["turns"] == persona.turns
    assert start.participant == f"sim-{persona.name}-3"
    end = events[-1]
    assert isinstance(end, SessionEnd) and end.reason == "completed"
    assert end.turns == end.turn == persona.turns
    turn = 0
    for ev in events[1:-1]:
        if isinstance(ev, Perception):
            turn += 1
            assert ev.source == "simulated"
            obj = ev.object
            decisions = 0
        assert ev.turn == turn
        if isinstance(ev, Utterance):
            assert parse(ev.text) == Parse(word=ev.word, particle=ev.particle)
            assert ev.label == label(WORLD, obj, ev.word)
        elif isinstance(ev, Decision):
            assert ev.attempt == decisions
            decisions += 1
        elif isinstance(ev, Correction):
            assert decisions == 1
            if ev.target == "utterance":
                assert ev.text is not None
                assert parse(ev.text) == Parse(word=ev.word or "", particle=ev.particle or "")
        elif isinstance(ev, Reward):
            assert ev.judged_turn == turn and decisions >= 1
            assert ev.latency_s is not None and ev.latency_s >= 0
    assert turn == persona.turns


def test_turns_last_four_to_six_seconds() -> None:
    stream = simulate("patient", "stepwise", seed=1)
    starts = [t for e, t in stream if isinstance(e, Perception)]
    gaps = [(b - a) / 1e9 for a, b in itertools.pairwise(starts)]
    assert min(gaps) >= 4.0 and max(gaps) <= 6.0


def test_corrections_redecide_and_the_reward_judges_the_truth() -> None:
    stream = events_of(simulate("staged", "stepwise", seed=2))
    corrections = [e for e in stream if isinstance(e, Correction)]
    assert len(corrections) > 10
    assert {c.target for c in corrections} == {"perception", "utterance"}
    for i, ev in enumerate(stream):
        if isinstance(ev, Correction):
            after = stream[i + 1]
            assert isinstance(after, Decision) and after.attempt == 1
            if ev.target == "perception":
                assert after.object == ev.object
            else:
                assert (after.word, after.particle) == (ev.word, ev.particle)


def test_turns_override_and_participant() -> None:
    stream = simulate("yes-only", "stepwise", seed=1, turns=5, participant="p7")
    start = stream[0][0]
    assert isinstance(start, SessionStart) and start.participant == "p7"
    assert start.metadata["teacher_params"]["turns"] == 5
    assert sum(isinstance(e, Perception) for e, _ in stream) == 5


def test_learner_params_are_recorded() -> None:
    stream = simulate("yes-only", "stepwise", seed=1, turns=3, params={"split_threshold": 0.7})
    start = stream[0][0]
    assert isinstance(start, SessionStart) and start.params["split_threshold"] == 0.7


# --------------------------------------------------------------------------- verification


@pytest.mark.parametrize("learner", LEARNERS)
@pytest.mark.parametrize("name", ["staged", "tightening"])
def test_derived_events_equal_a_fold_of_the_inputs(learner: str, name: str) -> None:
    reduce = pytest.importorskip("dalog.reduce.fold")
    start, inputs, derived = _split(simulate(name, learner, seed=5))
    assert reduce.fold(start, inputs) == derived
    assert list(reduce.derive(events_of(simulate(name, learner, seed=5)))) == events_of(
        simulate(name, learner, seed=5))


# --------------------------------------------------------------------------- paper behaviour
# Statistical versions over 100 seeds, with the batch closed loop (equal to simulate
# session by session: tests/teachers/test_batch_closed_loop.py).


def test_long_tightening_and_patient_sessions_learn_ka_eventually() -> None:
    """Sec. III-D-3 (S1, S9): given 300 turns, both learn ka (nod to Yes, shake to No, both
    above 0.9 to the end) in at least 90 of 100 sessions each.

    Which of the two gets there sooner is not asserted here (the censored, paired
    tightening ablation of analysis/personas.py reports it with its interval)."""
    for name in ("tightening", "patient"):
        res = simulate_batch(load_persona(name, {"turns": 300}), seeds=np.arange(100),
                             criteria=True)
        ka = res.arrays["criterion"][0, :, 0, WORLD.particles.index("ka")]
        assert (ka > 0).sum() >= 90, name


def test_yes_only_ends_nodding_to_yo_and_ka() -> None:
    """Sec. III-D-1: a short Yes-only session ends with nods to yo and ka: median
    P(nod) above 0.8 and nod the likelier response in at least 90 of 100 sessions."""
    res = simulate_batch(load_persona("yes-only"), seeds=np.arange(100))
    for particle in ("yo", "ka"):
        nod = res.used("motion", particle, "yes", "nod")[0]
        assert statistics.median(nod) > 0.8, particle
        assert (nod > 0.5).sum() >= 90, particle


def test_the_scalar_simulate_holds_the_same_statistics() -> None:
    """The same measure from 20 scalar sessions lies where the batch puts it."""
    nods = []
    for seed in range(20):
        stream = simulate("yes-only", "stepwise", seed=seed)
        last = [e for e, _ in stream if isinstance(e, QSnapshot) and e.block == "motion"][-1]
        key = "ka_yes" if "ka_yes" in last.states else "ka"
        nods.append(last.states[key]["nod"].p)
    batch = simulate_batch(load_persona("yes-only"), seeds=np.arange(20)).used(
        "motion", "ka", "yes", "nod")[0]
    assert nods == pytest.approx(batch.tolist(), abs=1e-12)
