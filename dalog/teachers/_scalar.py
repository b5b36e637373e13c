"""The scalar teacher: one session's turns, one at a time (what ``dalog simulate`` runs).

A :class:`Teacher` is a persona with a seed (and the world and lexicon it speaks):

* :meth:`Teacher.plan` ``(turn) -> TurnPlan``: what is shown and said (from the
  session's :func:`~dalog.teachers.schedule.schedule`), the text (written by
  :func:`dalog.world.lexicon.surface`), whether the system first mis-recognises the object or
  the utterance (the operator then corrects it before the reward), the reward latency and
  the turn's duration.
* :meth:`Teacher.reward` ``(plan, motion, speech, state) -> (+1 | -1, state)``: the
  persona's rule and tightenings (:func:`~dalog.teachers._tightening.judge`) applied to the
  true situation and the robot's final response; ``state`` counts the + rewards of each
  tightening situation (start from :meth:`Teacher.initial_state`).

Both are pure functions of (persona, seed, turn, inputs): every random choice is a
counter-based draw (:data:`~dalog.teachers.schedule.TEACHER_DRAWS`). No clock, no I/O, no
global random state.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Literal

import msgspec

from dalog.errors import ParameterError
from dalog.events import Label, Name, World
from dalog.teachers._tightening import TeacherState, initial_state, judge
from dalog.teachers.persona import (
    MAX_TURNS,
    Persona,
    load_persona,
    validate_persona,
    with_overrides,
)
from dalog.teachers.rules import RewardValue
from dalog.teachers.schedule import Schedule, draw, schedule
from dalog.world import default_world, label
from dalog.world.lexicon import STYLES, Lexicon, default_lexicon, surface, surfaces


def _pick(u: float, weights: Mapping[Any, float], order: tuple[str, ...]) -> str:
    """The first name (in ``order``) whose cumulative weight exceeds ``u * total``."""
    items = [(n, weights.get(n, 0.0)) for n in order if weights.get(n, 0.0) > 0.0]
    total = sum(w for _, w in items)
    acc = 0.0
    for name, weight in items:
        acc += weight
        if u * total < acc:
            return name
    return items[-1][0]


class Misrecognition(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """What the system first got on a turn when perception or speech recognition erred.

    ``target`` says which input was wrong; the other fields are the input as first
    received (for ``perception`` the wrong ``object`` and the true utterance; for
    ``utterance`` the true object and a wrong (word, particle, text)), and ``label`` its
    ground truth. The operator then issues a Correction with the plan's true values.
    """

    target: Literal["perception", "utterance"]
    object: Name
    word: Name
    particle: Name
    text: str
    label: Label


class TurnPlan(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """What the teacher does on one turn (the true situation, after any correction)."""

    turn: int
    phase: int
    object: Name
    word: Name
    particle: Name
    label: Label
    text: str
    misrecognition: Misrecognition | None
    latency_s: float
    duration_s: float


@dataclass(frozen=True)
class Teacher:
    """A persona with a seed (and the world and lexicon it speaks)."""

    persona: Persona
    seed: int
    world: World = field(default_factory=default_world)
    lexicon: Lexicon = field(default_factory=default_lexicon)

    def __post_init__(self) -> None:
        if not 0 <= self.seed < 2**63:
            raise ParameterError(f"teacher seed must be in [0, 2**63), got {self.seed}")

    @cached_property
    def schedule(self) -> Schedule:
        """This session's schedule (one row)."""
        return schedule(self.persona, self.world, [self.seed])

    def initial_state(self) -> TeacherState:
        return initial_state(self.persona)

    def _u(self, turn: int, purpose: str) -> float:
        return draw(self.seed, turn, purpose)

    def _text(self, turn: int, word: str, particle: str, purpose: str) -> str:
        # The style is drawn once per turn, so a mis-recognised text is written alike.
        style = _pick(self._u(turn, "text.style"), self.persona.styles, STYLES)
        variant = int(self._u(turn, f"{purpose}.variant") * (1 << 20))
        return surface(word, particle, style, variant, self.lexicon)  # type: ignore[arg-type]

    def plan(self, turn: int) -> TurnPlan:
        """The teacher's turn ``turn`` (1 .. turns): object shown, utterance, errors."""
        p = self.persona
        if not 1 <= turn <= p.turns:
            raise ParameterError(f"turn must be in [1, {p.turns}], got {turn}")
        world = self.world
        sched = self.schedule
        i = turn - 1
        particle = world.particles[int(sched.particle[0, i])]
        obj = world.objects[int(sched.object[0, i])]
        word = world.words[int(sched.word[0, i])]
        text = self._text(turn, word, particle, "text")
        mis: Misrecognition | None = None
        if len(world.objects) > 1 and self._u(turn, "misrecognise.perception") < \
                p.perception_error:
            others = [o for o in world.objects if o != obj]
            wrong = others[int(self._u(turn, "misrecognise.object") * len(others))]
            mis = Misrecognition(target="perception", object=wrong, word=word,
                                 particle=particle, text=text,
                                 label=label(world, wrong, word))
        elif self._u(turn, "misrecognise.utterance") < p.utterance_error:
            # A recognition error gets one of the two slots wrong: the word or the particle.
            combos = [(w, q) for w in world.words for q in world.particles
                      if (w == word) != (q == particle)]
            if combos:
                w2, q2 = combos[int(self._u(turn, "misrecognise.combo") * len(combos))]
                mis = Misrecognition(target="utterance", object=obj, word=w2, particle=q2,
                                     text=self._text(turn, w2, q2, "misrecognise.text"),
                                     label=label(world, obj, w2))
        lo, hi = p.latency_seconds
        latency = lo + (hi - lo) * self._u(turn, "latency") ** 2
        tlo, thi = p.turn_seconds
        duration = tlo + (thi - tlo) * self._u(turn, "duration")
        return TurnPlan(turn=turn, phase=p.phase_of(turn), object=obj, word=word,
                        particle=particle, label=label(world, obj, word), text=text,
                        misrecognition=mis, latency_s=latency, duration_s=duration)

    def reward(self, plan: TurnPlan, motion: str, speech: str, state: TeacherState
               ) -> tuple[RewardValue, TeacherState]:
        """The + or - for the robot's (final) response on ``plan``'s turn, and the new
        teacher state."""
        p = self.persona
        value, state, _ = judge(p, state, plan.label, plan.particle, motion, speech)
        if p.reward_noise > 0.0 and self._u(plan.turn, "reward.noise") < p.reward_noise:
            return (-1 if value == 1 else 1), state
        return value, state


def check_lexicon(persona: Persona, world: World, lexicon: Lexicon) -> None:
    """ParameterError unless ``lexicon`` writes every utterance in every style used."""
    for word in world.words:
        for particle in world.particles:
            for style, weight in persona.styles.items():
                if weight > 0.0 and not surfaces(word, particle, style, lexicon):
                    raise ParameterError(f"lexicon '{lexicon.name}' cannot write ({word}, "
                                         f"{particle}) in style {style}")


def resolve_persona(persona: str | Path | Persona, overrides: Mapping[str, Any] | None = None,
                    world: World | None = None) -> Persona:
    """A validated persona from a name, a file or a Persona, with optional overrides."""
    w = default_world() if world is None else world
    if isinstance(persona, Persona):
        per = validate_persona(persona, w, f"persona '{persona.name}'")
        return with_overrides(per, overrides, w) if overrides else per
    return load_persona(persona, overrides, w)


def make_teacher(persona: str | Path | Persona, seed: int, *,
                 overrides: Mapping[str, Any] | None = None, world: World | None = None,
                 lexicon: Lexicon | None = None) -> Teacher:
    """A Teacher from a persona (name, file or Persona), with optional overrides."""
    w = default_world() if world is None else world
    per = resolve_persona(persona, overrides, w)
    lex = default_lexicon() if lexicon is None else lexicon
    check_lexicon(per, w, lex)
    return Teacher(persona=per, seed=seed, world=w, lexicon=lex)


__all__ = ["MAX_TURNS", "Misrecognition", "Teacher", "TurnPlan", "check_lexicon",
           "make_teacher", "resolve_persona"]
