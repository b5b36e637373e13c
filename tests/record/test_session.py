"""dalog.Session: the live turn protocol, recorded as it happens."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest

from dalog import Session
from dalog import events as ev
from dalog.errors import OutputExistsError, ParseError, ProtocolError, WorldError
from dalog.mcap import read_events
from dalog.reduce.fold import derive


def _clock() -> itertools.count[int]:
    return itertools.count(1_700_000_000_000_000_000, 250_000_000)


def _session(path: Path, **kw: object) -> Session:
    c = _clock()
    return Session(path, participant="S1", learner="stepwise", seed=3,
                   clock=lambda: next(c), **kw)  # type: ignore[arg-type]


def test_a_turn_is_recorded_in_order_with_the_decision_and_updates(tmp_path: Path) -> None:
    f = tmp_path / "s.mcap"
    with _session(f) as s:
        s.perceive("apple")
        d = s.hear("ringo da yo")
        assert d.word == "apple" and d.particle == "yo" and d.turn == 1
        derived = s.reward(1)
        assert any(isinstance(e, ev.QSnapshot) for e in derived)
    events = list(read_events(f))
    kinds = [ev.kind_of(type(e)) for e in events]
    assert kinds[:5] == ["session_start", "perception", "utterance", "decision", "reward"]
    assert kinds[-1] == "session_end"
    assert [e.seq for e in events] == list(range(len(events)))
    end = events[-1]
    assert isinstance(end, ev.SessionEnd) and end.reason == "completed" and end.turns == 1
    reward = next(e for e in events if isinstance(e, ev.Reward))
    assert reward.latency_s == pytest.approx(0.25)


def test_the_recorded_session_verifies_against_a_fresh_fold(tmp_path: Path) -> None:
    f = tmp_path / "s.mcap"
    with _session(f) as s:
        for obj, text, r in [("apple", "ringo da yo", 1), ("banana", "ringo desu ka", -1),
                             ("banana", "oishi sou da ne", 1)]:
            s.perceive(obj)
            s.hear(text)
            s.reward(r)
    recorded = list(read_events(f))
    assert list(derive(recorded)) == recorded


@pytest.mark.filterwarnings("ignore::dalog.mcap.UnfinishedRecordingWarning")
@pytest.mark.parametrize("steps, error", [
    (["reward"], ProtocolError),
    (["hear"], ProtocolError),
    (["perceive", "perceive"], ProtocolError),
    (["perceive", "hear", "perceive"], ProtocolError),
    (["perceive", "hear", "hear"], ProtocolError),
    (["perceive", "hear", "reward", "reward"], ProtocolError),
])
def test_out_of_order_inputs_are_refused_and_record_nothing(
        tmp_path: Path, steps: list[str], error: type[Exception]) -> None:
    f = tmp_path / "s.mcap"
    with _session(f) as s:
        actions = {"perceive": lambda: s.perceive("apple"), "hear": lambda: s.hear("ringo da yo"),
                   "reward": lambda: s.reward(1)}
        for step in steps[:-1]:
            actions[step]()
        before = len(list(read_events(f)))
        with pytest.raises(error):
            actions[steps[-1]]()
        assert len(list(read_events(f))) == before
        assert not s.closed


def test_unknown_words_and_objects_are_refused_without_recording(tmp_path: Path) -> None:
    f = tmp_path / "s.mcap"
    with _session(f) as s:
        with pytest.raises(WorldError):
            s.perceive("cherry")
        s.perceive("apple")
        with pytest.raises(ParseError):
            s.hear("sakura da yo")
        with pytest.raises(ParseError):
            s.hear("ringo da")
        s.hear("ringo da yo")
    kinds = [ev.kind_of(type(e)) for e in read_events(f)]
    assert kinds.count("perception") == 1 and kinds.count("utterance") == 1


def test_a_correction_redecides_and_both_decisions_are_kept(tmp_path: Path) -> None:
    f = tmp_path / "s.mcap"
    with _session(f) as s:
        s.perceive("apple")
        first = s.hear("banana da yo")
        second = s.correct(text="ringo da yo", reason="misheard")
        assert second is not None and second.attempt == 1 and second.word == "apple"
        assert first.attempt == 0
        s.reward(1)
        s.perceive("apple")
        s.correct(obj="banana")  # before the utterance: no decision to redo
        d = s.hear("banana da ne")
        assert d.object == "banana"
    events = list(read_events(f))
    decisions = [e for e in events if isinstance(e, ev.Decision)]
    assert [d.attempt for d in decisions] == [0, 1, 0]
    corr = [e for e in events if isinstance(e, ev.Correction)]
    assert corr[0].target == "utterance" and corr[0].label == "yes"
    assert corr[1].target == "perception" and corr[1].object == "banana"


def test_refuses_to_overwrite_an_existing_file_unless_asked(tmp_path: Path) -> None:
    f = tmp_path / "s.mcap"
    f.write_bytes(b"precious")
    with pytest.raises(OutputExistsError):
        _session(f)
    assert f.read_bytes() == b"precious"
    _session(f, overwrite=True).close()
    assert next(read_events(f)).seq == 0


def test_an_exception_in_the_with_body_closes_the_session_as_interrupted(
        tmp_path: Path) -> None:
    f = tmp_path / "s.mcap"
    with pytest.raises(RuntimeError), _session(f) as s:
        s.perceive("apple")
        raise RuntimeError("robot fell over")
    end = list(read_events(f))[-1]
    assert isinstance(end, ev.SessionEnd) and end.reason == "interrupted" and end.turns == 0


def test_close_twice_is_harmless(tmp_path: Path) -> None:
    f = tmp_path / "s.mcap"
    s = _session(f)
    s.close()
    s.close()
    assert sum(isinstance(e, ev.SessionEnd) for e in read_events(f)) == 1
