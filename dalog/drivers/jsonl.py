"""The robot line protocol: JSON objects in on one stream, decisions out on another.

The robot's own processes (any language) drive a :class:`dalog.session.Session` by
writing one JSON object per line to dalog's standard input::

    {"type": "perception", "object": "apple", "source": "camera", "confidence": 0.93}
    {"type": "utterance", "text": "ringo da yo"}
    {"type": "reward", "value": 1}                      (or "+" / "-")
    {"type": "correction", "target": "utterance", "text": "banana da yo"}
    {"type": "correction", "target": "perception", "object": "banana"}
    {"type": "end"}

and read one JSON object per line from dalog's standard output, flushed at once:

* ``{"type": "ready", "file": "S13.mcap", "participant": "S13", "learner": "stepwise",
  "seed": 1}`` first, once the session is recorded and the learner is loaded: a robot
  that waits for it never counts dalog's start-up against the first decision;
* ``{"type": "decision", "turn": 1, "attempt": 0, "motion": "nod", "speech": "none",
  "belief": "yes", "seq": 3}`` for every utterance and every correction that makes the
  learner decide again (the robot acts on the last one);
* ``{"type": "error", "line": 7, "message": "..."}`` for a line that is not JSON, not an
  object of a known type, out of order (a reward before any decision) or names what the
  world does not know. Nothing is recorded for it and the session goes on;
* ``{"type": "end", "turns": 12, "reason": "completed", "file": "..."}`` last.

``perception`` may also carry ``"source"`` (camera, operator or simulated; default
camera) and ``"confidence"``; ``utterance`` may carry ``"word"`` and ``"particle"``
instead of text to be parsed. End of input without an ``end`` line ends the session as
``completed`` when its last turn was rewarded, otherwise as ``interrupted``.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import IO, Any

import msgspec

from dalog import events as ev
from dalog.errors import DalogError
from dalog.session import EndReason, Session

_decode = msgspec.json.Decoder().decode
_encode = msgspec.json.Encoder().encode

_SOURCES = ("camera", "operator", "simulated")


def decision_message(d: ev.Decision) -> dict[str, Any]:
    """The protocol's decision line for a Decision event."""
    return {"type": "decision", "turn": d.turn, "attempt": d.attempt, "motion": d.motion,
            "speech": d.speech, "belief": d.belief, "seq": d.seq}


class LineError(DalogError):
    """A protocol line that cannot be carried out."""


def _field(msg: dict[str, Any], name: str, kind: type | tuple[type, ...]) -> Any:
    if name not in msg:
        raise LineError(f"'{msg.get('type')}' needs a field '{name}'")
    value = msg[name]
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        raise LineError(f"field '{name}' has the wrong type")
    return value


def handle(session: Session, msg: Any) -> list[dict[str, Any]]:
    """Carry out one decoded line; returns the lines to write back (may raise LineError)."""
    if not isinstance(msg, dict):
        raise LineError("a line must be a JSON object")
    kind = msg.get("type")
    if kind == "perception":
        source = msg.get("source", "camera")
        if source not in _SOURCES:
            raise LineError(f"unknown source '{source}' (known: {', '.join(_SOURCES)})")
        conf = msg.get("confidence")
        if conf is not None and (not isinstance(conf, int | float) or not 0 <= conf <= 1):
            raise LineError("confidence must be a number in [0, 1]")
        session.perceive(_field(msg, "object", str), source=source,
                         confidence=None if conf is None else float(conf))
        return []
    if kind == "utterance":
        if "text" not in msg and "word" in msg:
            decision = session.hear("", word=_field(msg, "word", str),
                                    particle=_field(msg, "particle", str))
        else:
            decision = session.hear(_field(msg, "text", str))
        return [decision_message(decision)]
    if kind == "reward":
        value = msg.get("value")
        mapping = {1: 1, -1: -1, "+": 1, "-": -1, "+1": 1, "-1": -1}
        if isinstance(value, bool) or value not in mapping:
            raise LineError("a reward's value is 1, -1, '+' or '-'")
        session.reward(mapping[value])
        return []
    if kind == "correction":
        target = msg.get("target")
        if target == "perception":
            d = session.correct(obj=_field(msg, "object", str), reason=msg.get("reason", ""))
        elif target == "utterance":
            d = session.correct(text=_field(msg, "text", str), reason=msg.get("reason", ""))
        else:
            raise LineError("a correction's target is 'perception' or 'utterance'")
        return [] if d is None else [decision_message(d)]
    raise LineError(f"unknown line type {kind!r} (known: perception, utterance, reward, "
                    "correction, end)")


def ready_message(session: Session) -> dict[str, Any]:
    start = session.core.start
    return {"type": "ready", "file": str(session.path), "participant": start.participant,
            "learner": start.learner, "seed": start.seed}


def run(session: Session, lines: Iterable[str], out: IO[str]) -> EndReason:
    """Drive ``session`` from ``lines`` until an ``end`` line or end of input.

    Writes the ``ready`` line first. Returns the end reason; the caller closes the session
    with it.
    """
    def send(obj: dict[str, Any]) -> None:
        out.write(_encode(obj).decode() + "\n")
        out.flush()

    send(ready_message(session))

    for number, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line:
            continue
        try:
            msg = _decode(line)
        except msgspec.DecodeError:
            send({"type": "error", "line": number, "message": "not valid JSON"})
            continue
        if isinstance(msg, dict) and msg.get("type") == "end":
            return "completed"
        try:
            for reply in handle(session, msg):
                send(reply)
        except DalogError as exc:
            send({"type": "error", "line": number, "message": str(exc)})
    return "interrupted" if session.core.awaiting_reward else "completed"


def end_message(session: Session, reason: EndReason) -> dict[str, Any]:
    return {"type": "end", "turns": max(session.core.answered, 0), "reason": reason,
            "file": str(session.path)}


def send_end(session: Session, reason: EndReason, out: IO[str]) -> None:
    out.write(_encode(end_message(session, reason)).decode() + "\n")
    out.flush()
