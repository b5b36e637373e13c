"""Scripted teachers and event builders for the learner tests.

A scripted teacher is a tiny closed-loop policy: it picks what to show and say on each
turn, then looks at the robot's Decision and chooses the reward. Its randomness is its
own ``random.Random(seed)``, separate from the learner's counter-based draws.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import pytest

from dalog.events import (
    Correction,
    Decision,
    Event,
    Perception,
    Reward,
    SessionStart,
    Utterance,
    World,
    is_input,
)
from dalog.learners import get, make_start
from dalog.world import default_world, label

WORLD = default_world()


def message_of(call: Callable[[], object], *errors: type[Exception]) -> str:
    """The message of the error (one of ``errors``) that ``call`` raises; the test fails
    if it raises none."""
    with pytest.raises(errors) as info:
        call()
    return str(info.value)


def start(learner: str, seed: int = 0, **params: Any) -> SessionStart:
    """A SessionStart of ``learner`` in the default world with ``params`` overrides."""
    return make_start(learner, params, seed, None, "test")


def perception(turn: int, obj: str, seq: int = 0) -> Perception:
    return Perception(seq=seq, turn=turn, object=obj, source="simulated")


def utterance(turn: int, obj: str, word: str, particle: str, seq: int = 0,
              world: World = WORLD) -> Utterance:
    return Utterance(seq=seq, turn=turn, text=f"{word} da {particle}", word=word,
                     particle=particle, label=label(world, obj, word))


def reward(turn: int, value: int, seq: int = 0) -> Reward:
    assert value in (1, -1)
    return Reward(seq=seq, turn=turn, value=1 if value > 0 else -1, judged_turn=turn)


def correct_utterance(turn: int, obj: str, word: str, particle: str, seq: int = 0
                      ) -> Correction:
    return Correction(seq=seq, turn=turn, target="utterance", text=f"{word} da {particle}",
                      word=word, particle=particle, label=label(WORLD, obj, word))


def correct_perception(turn: int, obj: str, word: str | None = None, seq: int = 0
                       ) -> Correction:
    return Correction(seq=seq, turn=turn, target="perception", object=obj,
                      label=None if word is None else label(WORLD, obj, word))


class Teacher(Protocol):
    def utter(self, turn: int, rng: random.Random) -> tuple[str, str, str]:
        """(object shown, word, particle) of this turn."""

    def judge(self, decision: Decision, obj: str, word: str, particle: str) -> int:
        """+1 or -1 for the robot's decision."""


def _true_words(world: World, obj: str) -> list[str]:
    return [w for w in world.words if label(world, obj, w) == "yes"]


def _false_words(world: World, obj: str) -> list[str]:
    return [w for w in world.words if label(world, obj, w) == "no"]


@dataclass
class YesOnlyNodTeacher:
    """Only Yes-utterances (any object, a true word, any particle); rewards a nod."""

    world: World = WORLD

    def utter(self, turn: int, rng: random.Random) -> tuple[str, str, str]:
        obj = rng.choice(self.world.objects)
        return obj, rng.choice(_true_words(self.world, obj)), rng.choice(self.world.particles)

    def judge(self, decision: Decision, obj: str, word: str, particle: str) -> int:
        return 1 if decision.motion == "nod" else -1


@dataclass
class NoWithYoTeacher:
    """Utterances with ``yo`` are No-utterances with probability ``no_rate``; the rest
    are Yes-utterances. Rewards a nod to a Yes-utterance and a shake to a No-utterance."""

    no_rate: float = 0.5
    world: World = WORLD
    particles: tuple[str, ...] = field(default_factory=lambda: WORLD.particles)

    def utter(self, turn: int, rng: random.Random) -> tuple[str, str, str]:
        obj = rng.choice(self.world.objects)
        particle = rng.choice(self.particles)
        if particle == "yo" and rng.random() < self.no_rate:
            return obj, rng.choice(_false_words(self.world, obj)), particle
        return obj, rng.choice(_true_words(self.world, obj)), particle

    def judge(self, decision: Decision, obj: str, word: str, particle: str) -> int:
        want = "nod" if label(self.world, obj, word) == "yes" else "shake"
        return 1 if decision.motion == want else -1


def run_closed_loop(learner: str, teacher: Teacher, seed: int, turns: int,
                    params: Mapping[str, Any] | None = None) -> tuple[list[Event], Any]:
    """A whole session of ``turns`` turns against ``teacher``: (events, final state).

    The events are numbered as a recording is (derived events take s+1, s+2, ...).
    """
    lrn = get(learner)
    s = make_start(learner, dict(params or {}), seed, None, "scripted")
    state = lrn.init(s)
    rng = random.Random(seed)
    events: list[Event] = [s]
    seq = 1
    for t in range(1, turns + 1):
        obj, word, particle = teacher.utter(t, rng)
        p = perception(t, obj, seq)
        state, derived = lrn.step(state, p)
        events.append(p)
        seq += 1
        u = utterance(t, obj, word, particle, seq)
        state, derived = lrn.step(state, u)
        events.append(u)
        events.extend(derived)
        seq += 1 + len(derived)
        decision = derived[0]
        assert isinstance(decision, Decision)
        r = reward(t, teacher.judge(decision, obj, word, particle), seq)
        state, derived = lrn.step(state, r)
        events.append(r)
        events.extend(derived)
        seq += 1 + len(derived)
    return events, state


def state_before(events: list[Event], stop: int) -> Any:
    """The recording's learner's state after the inputs of ``events[1:stop]`` (the state
    in which ``events[stop]`` is stepped)."""
    lrn = get(events[0].learner)  # type: ignore[attr-defined]
    state = lrn.init(events[0])  # type: ignore[arg-type]
    for event in events[1:stop]:
        if is_input(event):
            state, _ = lrn.step(state, event)
    return state
