"""Simulated teachers: seeded, pure programs that play the person's side of a session.

docs/MODEL.md ("Simulated teachers") says what the personas are and why. The package:

* :mod:`~dalog.teachers.persona`: the :class:`Persona` data (one JSON file per
  participant in ``dalog/data/personas/``), its validation and loading;
* :mod:`~dalog.teachers.rules`: the reward rules;
* :mod:`~dalog.teachers._tightening`: tightening of evaluation, contingent on the robot;
* :mod:`~dalog.teachers.schedule`: what is said on which turn (exact counts per session);
* :mod:`~dalog.teachers._scalar`: the :class:`Teacher` of one session (``dalog simulate``);
* :mod:`~dalog.teachers.batch`: many sessions, parameter sets and seeds in one
  vectorised closed loop with the learners (``dalog replicate``, ``dalog fit``).
"""

from __future__ import annotations

from dalog.teachers._scalar import Misrecognition as Misrecognition
from dalog.teachers._scalar import Teacher as Teacher
from dalog.teachers._scalar import TurnPlan as TurnPlan
from dalog.teachers._scalar import make_teacher as make_teacher
from dalog.teachers._scalar import resolve_persona as resolve_persona
from dalog.teachers._tightening import TeacherState as TeacherState
from dalog.teachers._tightening import judge as judge
from dalog.teachers.persona import CORRECTION_DELAY_S as CORRECTION_DELAY_S
from dalog.teachers.persona import MAX_TURNS as MAX_TURNS
from dalog.teachers.persona import TABLE2_CELLS as TABLE2_CELLS
from dalog.teachers.persona import UTTERANCE_OFFSET_S as UTTERANCE_OFFSET_S
from dalog.teachers.persona import Counts as Counts
from dalog.teachers.persona import Persona as Persona
from dalog.teachers.persona import Phase as Phase
from dalog.teachers.persona import Tightening as Tightening
from dalog.teachers.persona import aliases as aliases
from dalog.teachers.persona import builtin_personas as builtin_personas
from dalog.teachers.persona import example_personas as example_personas
from dalog.teachers.persona import load_persona as load_persona
from dalog.teachers.persona import participant_names as participant_names
from dalog.teachers.persona import persona_names as persona_names
from dalog.teachers.persona import persona_to_json as persona_to_json
from dalog.teachers.persona import scaled_counts as scaled_counts
from dalog.teachers.persona import validate_persona as validate_persona
from dalog.teachers.persona import with_overrides as with_overrides
from dalog.teachers.rules import RULES as RULES
from dalog.teachers.rules import RewardValue as RewardValue
from dalog.teachers.rules import RuleName as RuleName
from dalog.teachers.rules import rule_reward as rule_reward
from dalog.teachers.rules import rule_table as rule_table
from dalog.teachers.schedule import TEACHER_DRAWS as TEACHER_DRAWS
from dalog.teachers.schedule import Schedule as Schedule
from dalog.teachers.schedule import draw as draw
from dalog.teachers.schedule import schedule as schedule

__all__ = [
    # Personas (persona)
    "CORRECTION_DELAY_S",
    "MAX_TURNS",
    "TABLE2_CELLS",
    "UTTERANCE_OFFSET_S",
    "Counts",
    "Persona",
    "Phase",
    "Tightening",
    "aliases",
    "builtin_personas",
    "example_personas",
    "load_persona",
    "participant_names",
    "persona_names",
    "persona_to_json",
    "scaled_counts",
    "validate_persona",
    "with_overrides",
    # Reward rules (rules)
    "RULES",
    "RewardValue",
    "RuleName",
    "rule_reward",
    "rule_table",
    # The scalar teacher (scalar)
    "Misrecognition",
    "Teacher",
    "TurnPlan",
    "make_teacher",
    "resolve_persona",
    # What a simulated teacher says on every turn (schedule)
    "TEACHER_DRAWS",
    "Schedule",
    "draw",
    "schedule",
    # Tightening of evaluation (tightening)
    "TeacherState",
    "judge",
]
