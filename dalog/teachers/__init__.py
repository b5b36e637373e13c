"""Simulated teachers: seeded, pure programs that play the person's side of a session.

docs/MODEL.md ("Simulated teachers") says what the personas are and why. The package:

* :mod:`~dalog.teachers.persona`: the :class:`Persona` data (one JSON file per
  participant in ``dalog/data/personas/``), its validation and loading;
* :mod:`~dalog.teachers.rules`: the reward rules;
* :mod:`~dalog.teachers.tightening`: tightening of evaluation, contingent on the robot;
* :mod:`~dalog.teachers.schedule`: what is said on which turn (exact counts per session);
* :mod:`~dalog.teachers.scalar`: the :class:`Teacher` of one session (``dalog simulate``);
* :mod:`~dalog.teachers.batch`: many sessions, parameter sets and seeds in one
  vectorised closed loop with the learners (``dalog replicate``, ``dalog fit``).
"""

from __future__ import annotations

from dalog.teachers.persona import (
    CORRECTION_DELAY_S,
    MAX_TURNS,
    TABLE2_CELLS,
    UTTERANCE_OFFSET_S,
    Counts,
    Persona,
    Phase,
    Tightening,
    aliases,
    builtin_personas,
    example_personas,
    load_persona,
    participant_names,
    persona_names,
    persona_to_json,
    scaled_counts,
    validate_persona,
    with_overrides,
)
from dalog.teachers.rules import RULES, RewardValue, RuleName, rule_reward, rule_table
from dalog.teachers.scalar import (
    Misrecognition,
    Teacher,
    TurnPlan,
    make_teacher,
    resolve_persona,
)
from dalog.teachers.schedule import TEACHER_DRAWS, Schedule, draw, schedule
from dalog.teachers.tightening import TeacherState, judge

__all__ = [
    "CORRECTION_DELAY_S",
    "MAX_TURNS",
    "RULES",
    "TABLE2_CELLS",
    "TEACHER_DRAWS",
    "UTTERANCE_OFFSET_S",
    "Counts",
    "Misrecognition",
    "Persona",
    "Phase",
    "RewardValue",
    "RuleName",
    "Schedule",
    "Teacher",
    "TeacherState",
    "Tightening",
    "TurnPlan",
    "aliases",
    "builtin_personas",
    "draw",
    "example_personas",
    "judge",
    "load_persona",
    "make_teacher",
    "participant_names",
    "persona_names",
    "persona_to_json",
    "resolve_persona",
    "rule_reward",
    "rule_table",
    "scaled_counts",
    "schedule",
    "validate_persona",
    "with_overrides",
]
