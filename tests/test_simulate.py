"""Closed-loop simulation: stream shape, determinism, self-verification, paper behaviour."""

from __future__ import annotations

import itertools
import statistics
from collections.abc import Sequence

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
    StateSplit,
    Utterance,
    is_input,
)
from dalog.lexicon import Parse, parse
from dalog.simulate import EPOCH_NS, TimedEvent, events_of, simulate
from dalog.teachers import load_persona, persona_names
from dalog.world import default_world, label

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
@pytest.mark.parametrize("name", persona_names())
def test_stream_follows_the_contracts(learner: str, name: str) -> None:
    stream = simulate(name, learner, seed=3)
    persona = load_persona(name)
    events = events_of(stream)
    assert [e.seq for e in events] == list(range(len(events)))
    times = [t for _, t in stream]
    assert times == sorted(times) and times[0] >= EPOCH_NS
    start = events[0]
    assert isinstance(start, SessionStart) and start.learner == learner and start.seed == 3
    assert start.metadata["teacher"] == name and start.metadata["simulated"] is True
    assert start.metadata["teacher_params"]["turns"] == persona.turns
    assert start.participant == f"sim-{name}-3"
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
    reduce = pytest.importorskip("dalog.reduce")
    start, inputs, derived = _split(simulate(name, learner, seed=5))
    assert reduce.fold(start, inputs) == derived
    assert list(reduce.derive(events_of(simulate(name, learner, seed=5)))) == events_of(
        simulate(name, learner, seed=5))


# --------------------------------------------------------------------------- paper behaviour


def _ka_learned_turn(stream: Sequence[TimedEvent]) -> int | None:
    """First turn after which ka's motion state is split and P(nod | ka_yes) and
    P(shake | ka_no) both exceed 0.9."""
    split = False
    for ev, _ in stream:
        if isinstance(ev, StateSplit) and ev.block == "motion" and ev.parent == "ka":
            split = True
        if split and isinstance(ev, QSnapshot) and ev.block == "motion":
            st = ev.states
            if st["ka_yes"]["nod"].p > 0.9 and st["ka_no"]["shake"].p > 0.9:
                return ev.turn
    return None


def test_long_tightening_and_patient_sessions_learn_ka_eventually() -> None:
    """Sec. III-D-3 (S1, S9): given 300 turns, both learn ka (nod to Yes, shake to No) in
    most of 20 sessions.

    Which of the two gets there sooner is not asserted here: over 20 seeds it depends on
    the seeds and the reward rule (a claim for the censored, paired comparison of the
    tightening ablation, not for a unit test).
    """
    never = 10**6
    reach: dict[str, list[int]] = {}
    for name in ("tightening", "patient"):
        turns = [_ka_learned_turn(simulate(name, "stepwise", seed=s, turns=300))
                 for s in range(20)]
        reach[name] = [never if t is None else t for t in turns]
    assert sum(t < never for t in reach["tightening"]) >= 18
    assert sum(t < never for t in reach["patient"]) >= 18


def test_yes_only_ends_nodding_to_yo_and_ka() -> None:
    """Sec. III-D-1: a short Yes-only session ends with nods to yo and ka."""
    nod: dict[str, list[float]] = {"yo": [], "ka": []}
    for seed in range(20):
        stream = simulate("yes-only", "stepwise", seed=seed)
        last = [e for e, _ in stream if isinstance(e, QSnapshot) and e.block == "motion"][-1]
        for particle in nod:
            key = f"{particle}_yes" if f"{particle}_yes" in last.states else particle
            nod[particle].append(last.states[key]["nod"].p)
    for particle, values in nod.items():
        assert statistics.median(values) > 0.8, (particle, values)
        assert sum(v > 0.5 for v in values) >= 16, (particle, values)
