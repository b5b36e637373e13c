"""dalog.reduce.fold and the turn protocol: derive, fold, teacher-forced replay, errors."""

from __future__ import annotations

import copy

import msgspec
import pytest

from dalog.errors import ProtocolError, WorldError
from dalog.events import (
    Decision,
    Event,
    QSnapshot,
    SessionEnd,
    SessionStart,
    is_input,
    without_seq,
)
from dalog.learners import get
from dalog.reduce.fold import derive, derive_with_report, fold

from scripted import (
    NoWithYoTeacher,
    YesOnlyNodTeacher,
    correct_perception,
    correct_utterance,
    perception,
    reward,
    run_closed_loop,
    start,
    utterance,
)


def inputs_only(events: list[Event]) -> list[Event]:
    return [e for e in events if is_input(e)]


def recording(learner: str = "stepwise", seed: int = 4, turns: int = 25) -> list[Event]:
    events, _ = run_closed_loop(learner, NoWithYoTeacher(), seed, turns)
    return events


# ---------------------------------------------------------------- turn protocol


@pytest.mark.parametrize("learner", ["switching", "stepwise"])
@pytest.mark.parametrize(("events", "message"), [
    ([reward(1, 1, 1)], "no decision in this turn"),
    ([utterance(1, "apple", "apple", "yo", 1)], "no perception"),
    ([perception(1, "apple", 1), reward(1, 1, 2)], "no decision in this turn"),
    ([perception(2, "apple", 1)], "expected turn 1"),
    ([perception(1, "apple", 1), perception(2, "apple", 2)], "still open"),
    ([perception(1, "apple", 1), utterance(1, "apple", "apple", "yo", 2),
      utterance(1, "apple", "apple", "yo", 4)], "use a Correction"),
    ([perception(1, "apple", 1), correct_utterance(1, "apple", "apple", "yo", 2)],
     "no utterance in this turn"),
    ([correct_perception(1, "apple", None, 1)], "no open turn"),
    ([perception(1, "apple", 1), utterance(1, "apple", "apple", "yo", 2),
      reward(1, 1, 4), reward(1, 1, 8)], "no decision in this turn"),
    ([SessionEnd(seq=1, turn=0, reason="completed", turns=0), perception(1, "apple", 2)],
     "already ended"),
])
def test_ill_ordered_input_is_a_protocol_error_naming_turn_and_seq(
        learner: str, events: list[Event], message: str) -> None:
    stream = [start(learner), *events]
    with pytest.raises(ProtocolError) as info:
        list(derive(stream))
    msg = str(info.value)
    bad = events[-1]
    assert message in msg
    assert f"turn {bad.turn} (seq {bad.seq})" in msg


def test_reward_of_another_turn_is_a_protocol_error() -> None:
    bad = msgspec.structs.replace(reward(1, 1, 4), judged_turn=0)
    stream = [start("stepwise"), perception(1, "apple", 1),
              utterance(1, "apple", "apple", "yo", 2), bad]
    with pytest.raises(ProtocolError, match="judges turn 0"):
        list(derive(stream))


def test_unknown_names_are_world_errors() -> None:
    stream = [start("switching"), perception(1, "cherry", 1)]
    with pytest.raises(WorldError, match="unknown object 'cherry'"):
        list(derive(stream))


def test_stream_must_open_with_a_session_start() -> None:
    with pytest.raises(ProtocolError, match="not a session start"):
        list(derive([perception(1, "apple", 0)]))
    with pytest.raises(ProtocolError, match="empty stream"):
        list(derive([]))
    with pytest.raises(ProtocolError, match="second session start"):
        list(derive([start("stepwise"), start("stepwise")]))


@pytest.mark.parametrize("learner", ["switching", "stepwise"])
def test_correction_redecides_with_attempt_plus_one_and_same_draws(learner: str) -> None:
    stream = [start(learner, seed=11), perception(1, "apple"),
              utterance(1, "apple", "apple", "yo"), correct_utterance(1, "apple", "banana", "ka"),
              correct_perception(1, "banana", "banana"), reward(1, 1)]
    out = list(derive(stream))
    d0, d1, d2 = [e for e in out if isinstance(e, Decision)]
    assert [d.attempt for d in (d0, d1, d2)] == [0, 1, 2]
    assert (d1.word, d1.particle, d1.object) == ("banana", "ka", "apple")
    assert (d2.word, d2.particle, d2.object) == ("banana", "ka", "banana")
    for b in d0.blocks:
        assert d0.blocks[b].draw == d1.blocks[b].draw == d2.blocks[b].draw
    # the reward judges the last decision: the corrected particle learns
    snaps = {e.block: e for e in out if isinstance(e, QSnapshot)}
    lrn = get(learner)
    speech_ka = snaps["speech"].states["ka"][d2.speech].q
    assert speech_ka == pytest.approx(0.1)
    assert all(v.q == 0.0 for v in snaps["speech"].states["yo"].values())
    assert lrn.name == learner


def test_perception_correction_before_the_utterance_only_replaces_the_object() -> None:
    lrn = get("stepwise")
    state = lrn.init(start("stepwise"))
    state, _ = lrn.step(state, perception(1, "apple"))
    state, out = lrn.step(state, correct_perception(1, "banana"))
    assert out == ()
    _, (d,) = lrn.step(state, utterance(1, "banana", "tasty", "ne"))
    assert isinstance(d, Decision) and d.object == "banana"
    assert d.blocks["memory"].state == "banana_tasty"


# ---------------------------------------------------------------- derive and fold


@pytest.mark.parametrize("learner", ["switching", "stepwise"])
def test_rederiving_a_recording_reproduces_it_exactly(learner: str) -> None:
    rec = recording(learner)
    assert list(derive(rec)) == rec
    assert list(derive(inputs_only(rec))) == rec  # inputs alone suffice


@pytest.mark.parametrize("learner", ["switching", "stepwise"])
def test_fold_of_the_inputs_gives_the_recorded_derived_events(learner: str) -> None:
    rec = recording(learner)
    start_ev = rec[0]
    assert isinstance(start_ev, SessionStart)
    derived = [e for e in rec if not is_input(e)]
    assert fold(start_ev, inputs_only(rec)[1:]) == derived
    assert fold(start_ev, rec[1:]) == derived  # recorded derived events are skipped


def test_derive_renumbers_seq_and_drops_recorded_derived_events() -> None:
    rec = recording("stepwise", turns=8)
    junk = [msgspec.structs.replace(e, seq=1000 + i) for i, e in enumerate(rec)]
    out = list(derive(junk))
    assert [e.seq for e in out] == list(range(len(out)))
    assert [without_seq(e) for e in out] == [without_seq(e) for e in rec]


def test_derive_with_other_params_merges_overrides_onto_recorded_params() -> None:
    rec = recording("stepwise")
    s0 = rec[0]
    assert isinstance(s0, SessionStart)
    s0 = msgspec.structs.replace(s0, params={**s0.params, "tau": 0.5})
    out = list(derive([s0, *rec[1:]], params={"alpha": "0.3"}, seed=99))
    new = out[0]
    assert isinstance(new, SessionStart)
    assert new.params["alpha"] == 0.3 and new.params["tau"] == 0.5 and new.seed == 99
    assert new.participant == s0.participant
    assert inputs_only(out)[1:] != [] and [without_seq(e) for e in inputs_only(out)[1:]] == [
        without_seq(e) for e in inputs_only(rec)[1:]]
    d = next(e for e in out if isinstance(e, Decision))
    assert d.blocks["motion"].draw != next(
        e for e in rec if isinstance(e, Decision)).blocks["motion"].draw  # seed changed


def test_derive_with_another_learner_starts_from_its_defaults() -> None:
    rec = recording("switching")
    out = list(derive(rec, learner="stepwise", params={"split_threshold": 0.6}))
    new = out[0]
    assert isinstance(new, SessionStart)
    assert new.learner == "stepwise"
    assert new.params == {**get("stepwise").params_type().to_dict(), "split_threshold": 0.6}
    assert any(isinstance(e, Decision) and "memory" in e.blocks for e in out)


def test_teacher_forced_replay_with_same_params_reproduces_with_no_divergence() -> None:
    for learner in ("switching", "stepwise"):
        rec = recording(learner)
        out, report = derive_with_report(rec, forced=True)
        assert out == rec
        assert report.count == 0 and report.first_turn is None
        assert report.decisions == sum(isinstance(e, Decision) for e in rec)


@pytest.mark.parametrize("learner", ["switching", "stepwise"])
def test_teacher_forced_replay_with_other_params_keeps_choices_and_reports_divergence(
        learner: str) -> None:
    rec = recording(learner, turns=60)
    out, report = derive_with_report(rec, forced=True, params={"tau": 0.05, "alpha": 0.5})
    old = [e for e in rec if isinstance(e, Decision)]
    new = [e for e in out if isinstance(e, Decision)]
    assert len(old) == len(new)
    for a, b in zip(old, new, strict=True):
        assert (a.motion, a.speech, a.belief) == (b.motion, b.speech, b.belief)
        kept = "process" if learner == "switching" else "memory"
        assert a.blocks[kept].action == b.blocks[kept].action
    assert report.count > 0
    assert report.first_turn == report.divergences[0].turn
    lrn = get(learner)
    assert [d.turn for d in report.divergences] == [
        d.turn for d in new if lrn.divergences(d)]
    assert sum(report.by_block().values()) >= report.count
    # not forced: the new learner follows its own draws, never diverging
    _, free = derive_with_report(rec, params={"tau": 0.05, "alpha": 0.5})
    assert free.count == 0


def test_forced_replay_needs_the_recorded_decisions() -> None:
    rec = recording("stepwise", turns=3)
    with pytest.raises(ProtocolError, match="forced replay needs the recorded decision"):
        list(derive(inputs_only(rec), forced=True))


def test_forced_decision_of_another_input_is_rejected() -> None:
    rec = recording("stepwise", turns=3)
    i = next(k for k, e in enumerate(rec) if isinstance(e, Decision))
    d = rec[i]
    assert isinstance(d, Decision)
    other = "yo" if d.particle != "yo" else "ka"
    bad = [*rec[:i], msgspec.structs.replace(d, particle=other), *rec[i + 1:]]
    with pytest.raises(ProtocolError, match="forced decision answers"):
        list(derive(bad, forced=True))


def test_step_never_mutates_its_input_state() -> None:
    for learner in ("switching", "stepwise"):
        rec, _ = run_closed_loop(learner, YesOnlyNodTeacher(), 2, 5)
        lrn = get(learner)
        s0 = rec[0]
        assert isinstance(s0, SessionStart)
        state = lrn.init(s0)
        for ev in inputs_only(rec)[1:]:
            before, h = copy.deepcopy(state), hash(state)
            new, _ = lrn.step(state, ev)
            assert state == before and hash(state) == h
            state = new
