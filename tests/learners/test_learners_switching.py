"""The switching learner (Experiment 1): process choice, recall & comparison, memory."""

from __future__ import annotations

from typing import Any

import pytest

from dalog.events import Decision, DerivedEvent, QSnapshot
from dalog.learners import SWITCHING, SwitchingState
from dalog.learners.base import softmax

from scripted import perception, reward, start, utterance

LRN = SWITCHING


def fresh(seed: int = 0, **params: Any) -> SwitchingState:
    return LRN.init(start("switching", seed=seed, **params))


def decide(state: SwitchingState, obj: str, word: str, particle: str, turn: int = 1
           ) -> tuple[SwitchingState, Decision]:
    state, _ = LRN.step(state, perception(turn, obj, 10 * turn))
    state, (d,) = LRN.step(state, utterance(turn, obj, word, particle, 10 * turn + 1))
    assert isinstance(d, Decision)
    return state, d


def rewarded(state: SwitchingState, value: int, turn: int = 1
             ) -> tuple[SwitchingState, tuple[DerivedEvent, ...]]:
    return LRN.step(state, reward(turn, value, 10 * turn + 3))


def snap(events: tuple[DerivedEvent, ...], block: str) -> QSnapshot:
    s = next(e for e in events if isinstance(e, QSnapshot) and e.block == block)
    return s


def force_process(state: SwitchingState, particle: str, process: str) -> SwitchingState:
    """Make ``process`` near-certain for ``particle`` (p > 0.998)."""
    other = "recall" if process == "memorize" else "memorize"
    return LRN.with_q(state, "process", particle, {process: 1.0, other: 0.0})


def test_memorize_nods_and_leaves_recall_fields_empty() -> None:
    state = force_process(fresh(), "ka", "memorize")
    _, d = decide(state, "apple", "banana", "ka")
    assert d.blocks["process"].action == "memorize"
    assert d.motion == "nod"
    assert d.recall_probability is None and d.verified is None and d.belief is None
    assert set(d.blocks) == {"process", "speech"}


@pytest.mark.parametrize(("q_word", "threshold", "verified"), [
    (1.0, 0.4, True),  # p = e^6.25/(e^6.25 + 2) = 0.996 > 0.4
    (0.0, 0.4, False),  # p = 1/3 < 0.4
    (0.0, 0.3, True),  # 1/3 > 0.3
])
def test_recall_verifies_only_above_threshold_else_shakes(
        q_word: float, threshold: float, verified: bool) -> None:
    state = force_process(fresh(recall_threshold=threshold), "ka", "recall")
    state = LRN.with_q(state, "memory", "apple", {"banana": q_word})
    _, d = decide(state, "apple", "banana", "ka")
    assert d.blocks["process"].action == "recall"
    p = softmax((0.0, q_word, 0.0), 0.16)[1]
    assert d.recall_probability == pytest.approx(p)
    assert d.verified is verified
    assert d.motion == ("nod" if verified else "shake")


def test_recall_at_exactly_the_threshold_is_not_verified() -> None:
    """'exceeds' is strict: P(word | object) == threshold -> shake."""
    p = softmax((0.0, 0.0, 0.0), 0.16)[0]
    state = force_process(fresh(recall_threshold=p), "yo", "recall")
    _, d = decide(state, "banana", "apple", "yo")
    assert d.recall_probability == p
    assert d.verified is False and d.motion == "shake"


def test_memory_update_is_reversed_after_a_shake() -> None:
    state = force_process(fresh(), "ka", "recall")
    state, d = decide(state, "apple", "banana", "ka")
    assert d.motion == "shake"
    _, out = rewarded(state, +1)
    assert snap(out, "memory").states["apple"]["banana"].q == pytest.approx(-0.1)
    # a nod after memorize is not reversed
    state = force_process(fresh(), "ka", "memorize")
    state, d = decide(state, "apple", "banana", "ka")
    _, out = rewarded(state, +1)
    assert snap(out, "memory").states["apple"]["banana"].q == pytest.approx(0.1)


def test_memory_learns_after_a_verified_recall_under_always() -> None:
    state = force_process(fresh(), "ka", "recall")
    state = LRN.with_q(state, "memory", "apple", {"apple": 1.0})
    state, d = decide(state, "apple", "apple", "ka")
    assert d.motion == "nod"
    _, out = rewarded(state, -1)
    assert snap(out, "memory").states["apple"]["apple"].q == pytest.approx(1.0 + 0.1 * -2.0)


def test_memorize_only_leaves_memory_alone_after_recall() -> None:
    state = force_process(fresh(memory_update="memorize_only"), "ka", "recall")
    state, d = decide(state, "apple", "banana", "ka")
    assert d.motion == "shake"
    _, out = rewarded(state, +1)
    assert snap(out, "memory").states["apple"]["banana"].q == 0.0
    # ... but learns after memorize
    state = force_process(fresh(memory_update="memorize_only"), "ka", "memorize")
    state, _ = decide(state, "apple", "banana", "ka")
    _, out = rewarded(state, -1)
    assert snap(out, "memory").states["apple"]["banana"].q == pytest.approx(-0.1)


def test_process_and_speech_learn_the_reward_of_the_heard_particle() -> None:
    state = force_process(fresh(), "ne", "recall")
    state = LRN.with_q(state, "speech", "ne", {"nee": 1.0})
    state, d = decide(state, "banana", "tasty", "ne")
    assert d.speech == "nee"
    _, out = rewarded(state, -1)
    proc = snap(out, "process").states
    assert proc["ne"]["recall"].q == pytest.approx(1.0 - 0.2)
    assert proc["ne"]["memorize"].q == 0.0
    assert proc["yo"]["recall"].q == 0.0
    assert snap(out, "speech").states["ne"]["nee"].q == pytest.approx(0.8)


def test_reward_yields_one_snapshot_per_block_in_order_with_seq() -> None:
    state, _ = decide(fresh(), "apple", "apple", "yo")
    _, out = rewarded(state, 1)
    assert [type(e) for e in out] == [QSnapshot] * 3
    assert [e.block for e in out if isinstance(e, QSnapshot)] == ["process", "speech", "memory"]
    assert [e.seq for e in out] == [14, 15, 16]
    assert all(e.turn == 1 for e in out)
    mem = snap(out, "memory").states
    assert list(mem) == ["apple", "banana"] and list(mem["apple"]) == ["apple", "banana", "tasty"]


def test_teacher_forced_keeps_process_speech_and_motion_and_reports_motion() -> None:
    """The recorded recall+nod is kept although memory no longer verifies it."""
    state = force_process(fresh(), "ka", "recall")
    learned = LRN.with_q(state, "memory", "apple", {"banana": 1.0})
    _, recorded = decide(learned, "apple", "banana", "ka")
    assert recorded.motion == "nod" and recorded.verified
    state, forced = decide_forced(state, recorded)  # memory at q_init: p = 1/3 -> shake
    assert forced.blocks["process"].action == "recall"
    assert forced.speech == recorded.speech
    assert forced.motion == "nod" and forced.verified is False
    assert LRN.divergences(forced) == ("motion",)
    assert LRN.divergences(recorded) == ()
    # the reward update uses the kept motion (nod: not reversed)
    _, out = rewarded(state, +1)
    assert snap(out, "memory").states["apple"]["banana"].q == pytest.approx(0.1)


def decide_forced(state: SwitchingState, recorded: Decision) -> tuple[SwitchingState, Decision]:
    state, _ = LRN.step(state, perception(1, recorded.object, 10))
    state, (d,) = LRN.step(
        state, utterance(1, recorded.object, recorded.word, recorded.particle, 11),
        forced=recorded)
    assert isinstance(d, Decision)
    return state, d
