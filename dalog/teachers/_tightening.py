"""Tightening of evaluation (Sec. III-C of the paper), contingent on the robot's progress.

A persona's ``tightenings`` each name a situation and a response (label, particle, robot
motion, robot speech) that its reward rule rewards, and a count ``after``. The teacher
rewards that response + the first ``after`` times the robot gives it in that situation,
and - every time after (participant S1: a Yes-utterance with ka answered with no motion
and *nee*, + three times, then - three times). So a tightening happens when the robot has
shown the response often enough, not at a fixed turn, and each listed situation tightens
on its own (S1 tightened four times). ``after = 0`` punishes the response from the start:
the same persona never tightened, with its final criterion throughout.

The teacher's state is the number of + rewards given so far in each situation
(:data:`TeacherState`). :func:`judge` is the scalar teacher's rule, :func:`judge_batch`
the same over arrays of sessions; the tests hold them equal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from dalog.events import World
from dalog.teachers.persona import Persona
from dalog.teachers.rules import LABELS, MOTIONS, SPEECHES, RewardValue, rule_reward, rule_table

#: + rewards given so far in each of the persona's tightening situations.
TeacherState = tuple[int, ...]
I64 = npt.NDArray[np.int64]
Bool = npt.NDArray[np.bool_]


def initial_state(persona: Persona) -> TeacherState:
    return (0,) * len(persona.tightenings)


def judge(persona: Persona, state: TeacherState, lab: str, particle: str, motion: str,
          speech: str) -> tuple[RewardValue, TeacherState, int | None]:
    """The rule's reward, or -1 in a situation already tightened; the new state; the index
    of the tightening that punished (None if none did)."""
    situation = (lab, particle, motion, speech)
    base = rule_reward(persona.reward, lab, particle, motion, speech, persona.nee_particles)
    for k, tg in enumerate(persona.tightenings):
        if tg.situation() == situation:
            if state[k] >= tg.after:
                return -1, state, k
            return base, (*state[:k], state[k] + 1, *state[k + 1:]), None
    return base, state, None


@dataclass(frozen=True)
class BatchJudge:
    """A persona's rule and tightenings as arrays (indices: world particles, the action
    orders of :mod:`dalog.teachers.rules`)."""

    table: npt.NDArray[np.int8]  # [label, particle, motion, speech]
    label: I64
    particle: I64
    motion: I64
    speech: I64
    after: I64

    @classmethod
    def of(cls, persona: Persona, world: World) -> BatchJudge:
        tg = persona.tightenings
        return cls(
            table=rule_table(persona.reward, world.particles, persona.nee_particles),
            label=np.asarray([LABELS.index(t.label) for t in tg], dtype=np.int64),
            particle=np.asarray([world.particles.index(t.particle) for t in tg],
                                dtype=np.int64),
            motion=np.asarray([MOTIONS.index(t.motion) for t in tg], dtype=np.int64),
            speech=np.asarray([SPEECHES.index(t.speech) for t in tg], dtype=np.int64),
            after=np.asarray([t.after for t in tg], dtype=np.int64))

    @property
    def size(self) -> int:
        return len(self.after)


def judge_batch(judge_: BatchJudge, counts: I64, no: Bool, particle: I64, motion: I64,
                speech: I64) -> tuple[npt.NDArray[np.float64], Bool]:
    """:func:`judge` for every session: rewards (float, +-1) and, per tightening, which
    sessions it punished (shape ``(K, N)``). ``counts`` (``(K, N)``) is updated in place."""
    lab = no.astype(np.int64)
    value = judge_.table[lab, particle, motion, speech].astype(np.float64)
    hits = np.zeros((judge_.size, len(value)), dtype=np.bool_)
    for k in range(judge_.size):
        match = ((lab == judge_.label[k]) & (particle == judge_.particle[k])
                 & (motion == judge_.motion[k]) & (speech == judge_.speech[k]))
        if not match.any():
            continue
        hit = match & (counts[k] >= judge_.after[k])
        value[hit] = -1.0
        counts[k] += match & ~hit
        hits[k] = hit
    return value, hits
