"""Closed-loop simulation: a simulated teacher (:mod:`dalog.teachers`) and a learner.

:func:`simulate` returns the complete event stream of one session, as a live recording
would hold it, each event with a synthetic MCAP log time in ns. Pure: no I/O, no clock;
the same arguments give the same stream.

Per turn ``t`` (CONTRACTS.md turn protocol, seq numbered in write order)::

    Perception(source="simulated")      at t0            (a wrong object on a perception error)
    Utterance(text, word, particle)     at t0 + 1.0 s    (a wrong parse on a speech error)
      Decision                          (the learner's, same log time)
    [Correction                         at + 0.8 s       (the operator's, with the truth)
      Decision attempt 1]
    Reward(latency_s)                   at the last input + latency
      StateSplit / PolicyChange / QSnapshot ...          (the learner's, same log time)

and the next turn starts ``duration_s`` (persona ``turn_seconds``) after ``t0``. The
session starts at a fixed epoch derived from the seed (2020-01-01 UTC plus up to a year)
and ends with ``SessionEnd(reason="completed")`` at the end of the last turn.

The teacher and the learner share the session seed; their draws are keyed in different
domains (:data:`dalog.teachers.TEACHER_DRAWS` and :data:`dalog.learners.rng.LEARNER`), so they
are independent. :mod:`dalog.teachers.batch` runs the same closed loop for many sessions at
once and gives, session by session, the same decisions, rewards and Q values.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

import msgspec

from dalog.events import Decision, Event, World
from dalog.learners import CommonParams, make_start
from dalog.record.session import SessionCore
from dalog.teachers import (
    CORRECTION_DELAY_S,
    UTTERANCE_OFFSET_S,
    Persona,
    draw,
    make_teacher,
)
from dalog.world.lexicon import Lexicon, default_lexicon

EPOCH_NS: Final = 1_577_836_800 * 10**9  # 2020-01-01T00:00:00Z
_YEAR_S: Final = 365 * 24 * 3600
_NS: Final = 10**9

TimedEvent = tuple[Event, int]


def _ns(seconds: float) -> int:
    return round(seconds * _NS)


def _json_value(obj: object) -> Any:
    """``obj`` as plain JSON values (lists, not tuples), as a recording decodes it."""
    return msgspec.json.decode(msgspec.json.encode(obj))


def start_time_ns(seed: int) -> int:
    """The synthetic log time of a simulated session's start (whole seconds)."""
    return EPOCH_NS + int(draw(seed, 0, "epoch") * _YEAR_S) * _NS


def simulate(persona: str | Path | Persona, learner_name: str, *,
             params: CommonParams | Mapping[str, object] | None = None, seed: int,
             turns: int | None = None, participant: str | None = None,
             persona_overrides: Mapping[str, Any] | None = None,
             world: World | None = None, lexicon: Lexicon | None = None,
             ) -> list[TimedEvent]:
    """The complete event stream of a simulated session, with log times in ns.

    ``persona``: a built-in name, a persona JSON file or a Persona; ``persona_overrides``
    replace its fields; ``turns`` (default: the persona's) is the number of turns (the
    persona's counts scaled to it, :func:`dalog.teachers.scaled_counts`). ``params``: the learner's
    parameters (a params Struct or a mapping of overrides; None: the defaults of docs/MODEL.md).
    ``participant`` defaults to ``sim-<persona>-<seed>``. The SessionStart's metadata
    holds ``teacher`` (the persona name), ``teacher_params`` (the whole persona) and
    ``simulated: True``.
    """
    overrides = dict(persona_overrides or {})
    if turns is not None:
        overrides["turns"] = turns
    lex = default_lexicon() if lexicon is None else lexicon
    teacher = make_teacher(persona, seed, overrides=overrides or None, world=world,
                           lexicon=lex)
    per = teacher.persona
    start = make_start(
        learner_name, params, seed=seed, world=teacher.world,
        participant=participant if participant is not None else f"sim-{per.name}-{seed}",
        lexicon=lex.name,
        metadata={"teacher": per.name, "teacher_params": _json_value(per),
                  "simulated": True})
    core = SessionCore(start, lexicon=lex)
    t_ns = start_time_ns(seed)
    out: list[TimedEvent] = [(start, t_ns)]

    def record(events: list[Event], at_ns: int) -> Decision | None:
        out.extend((e, at_ns) for e in events)
        return next((e for e in reversed(events) if isinstance(e, Decision)), None)

    judged = teacher.initial_state()
    for turn in range(1, per.turns + 1):
        plan = teacher.plan(turn)
        mis = plan.misrecognition
        seen = mis.object if mis is not None and mis.target == "perception" else plan.object
        heard = mis if mis is not None else plan
        record(core.perceive(seen, "simulated"), t_ns)
        at = t_ns + _ns(UTTERANCE_OFFSET_S)
        decision = record(core.hear(heard.text, heard.word, heard.particle), at)
        if mis is not None:
            at += _ns(CORRECTION_DELAY_S)
            if mis.target == "perception":
                fix = core.correct(obj=plan.object, reason="simulated perception error")
            else:
                fix = core.correct(text=plan.text, word=plan.word, particle=plan.particle,
                                   reason="simulated speech recognition error")
            decision = record(fix, at)
        if decision is None:  # pragma: no cover - a learner bug, not a user error
            raise AssertionError(f"learner '{learner_name}' made no decision")
        value, judged = teacher.reward(plan, decision.motion, decision.speech, judged)
        record(core.reward(value, latency_s=plan.latency_s), at + _ns(plan.latency_s))
        t_ns += _ns(plan.duration_s)
    record(core.end("completed"), t_ns)
    return out


def events_of(stream: list[TimedEvent]) -> list[Event]:
    """The events of a timed stream, without their log times."""
    return [e for e, _ in stream]
