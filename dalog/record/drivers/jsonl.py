"""The robot line protocol: JSON objects in on one stream, decisions out on another.

The robot's own processes (any language) drive a :class:`dalog.record.session.Session` by
writing one JSON object per line to dalog's standard input::

    {"type": "perception", "object": "apple", "source": "camera", "confidence": 0.93}
    {"type": "utterance", "text": "ringo da yo"}
    {"type": "reward", "value": 1}                      (or "+" / "-")
    {"type": "correction", "target": "utterance", "text": "banana da yo"}
    {"type": "correction", "target": "perception", "object": "banana"}
    {"type": "undo"}                                    (takes back the last reward)
    {"type": "end"}

and, beside the turns, the robot's side streams (``dalog.events.side``; never seen by a
learner, each recorded at once in the current turn, no reply):

    {"type": "note", "text": "the participant laughed"}
    {"type": "frame", "data": "<base64 JPEG>", "time_ns": 1766400000000000000}
    {"type": "audio", "data": "<base64 pcm-s16>", "sample_rate": 16000, "channels": 1,
     "time_ns": 1766400000000000000}
    {"type": "media", "medium": "camera", "state": "granted", "device": "head camera"}
    {"type": "span", "start_ns": 1766400000000000000, "end_ns": 1766400001500000000}

``time_ns`` is the capture time (Unix time, ns; default: when the line arrives) and a
frame may say ``"format"`` (``jpeg``, default; or ``h264``, ``vp8``, ``vp9``, ``av1``);
``span`` marks where the turn's utterance is in the sound. A frame or a block of sound
outside the bounds of :mod:`dalog.record.media` (size, format, sample rate, rate) gets an
error line, as any bad line does.

and read one JSON object per line from dalog's standard output, flushed at once:

* ``{"type": "ready", "file": "S13.mcap", "participant": "S13", "learner": "stepwise",
  "seed": 1}`` first, once the session is recorded and the learner is loaded: a robot
  that waits for it never counts dalog's start-up against the first decision;
* ``{"type": "decision", "turn": 1, "attempt": 0, "motion": "nod", "speech": "none",
  "belief": "yes", "seq": 3}`` for every utterance and every correction that makes the
  learner decide again (the robot acts on the last one);
* ``{"type": "undone", "turn": 3, "undone_seq": 17}`` when an ``undo`` took back the
  reward of turn 3 (allowed before the next perception, once per reward): the turn awaits
  a new reward for its last decision;
* ``{"type": "error", "line": 7, "message": "..."}`` for a line that is not JSON (invalid
  UTF-8, NUL bytes, nesting deeper than the decoder allows, numbers out of range), not an
  object of a known type, out of order (a reward before any decision), too long for its
  schema, or naming what the world does not know. Nothing is recorded for it and the
  session goes on. A line longer than :data:`MAX_LINE` bytes (2 MiB) gets one error and
  the rest of it is discarded, so memory stays bounded whatever arrives;
* ``{"type": "error", "line": 9, "message": "S13.mcap: cannot write it: No space left on
  device (ENOSPC)", "fatal": true}`` when the recording itself fails: the session is over
  (it ends as ``interrupted``; every complete message is kept) and dalog exits non-zero;
* ``{"type": "end", "turns": 12, "reason": "completed", "file": "..."}`` last.

``perception`` may also carry ``"source"`` (camera, operator or simulated; default
camera) and ``"confidence"``; ``utterance`` may carry ``"word"`` and ``"particle"``
instead of text to be parsed. End of input without an ``end`` line ends the session as
``completed`` when its last turn was rewarded, otherwise as ``interrupted``.
"""

from __future__ import annotations

import base64
import binascii
import contextlib
import json
from collections.abc import Callable, Iterable, Iterator
from typing import IO, Any, Final

import msgspec

from dalog import events as ev
from dalog.errors import DalogError, StorageError
from dalog.record.session import EndReason, Session
from dalog.run.signals import fd_of, read_ready

#: The longest line dalog reads (bytes, newline excluded); longer lines get an error and
#: the rest of them is discarded. Every valid line is far shorter (a text is at most
#: ``events.LIMITS["text"]`` characters).
MAX_LINE: Final = 2 << 20
#: How much of standard input is read at a time (bytes).
CHUNK: Final = 1 << 16

_decode_json = msgspec.json.Decoder().decode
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
        if isinstance(value, bool) or not isinstance(value, int | str) or value not in mapping:
            raise LineError("a reward's value is 1, -1, '+' or '-'")
        session.reward(mapping[value])
        return []
    if kind == "undo":
        u = session.undo(_optional_text(msg, "reason"))
        return [{"type": "undone", "turn": u.turn, "undone_seq": u.undone_seq}]
    if kind == "correction":
        target = msg.get("target")
        if target == "perception":
            d = session.correct(obj=_field(msg, "object", str),
                                reason=_optional_text(msg, "reason"))
        elif target == "utterance":
            d = session.correct(text=_field(msg, "text", str),
                                reason=_optional_text(msg, "reason"))
        else:
            raise LineError("a correction's target is 'perception' or 'utterance'")
        return [] if d is None else [decision_message(d)]
    if isinstance(kind, str) and kind in _SIDE:
        _SIDE[kind](session, msg)
        return []
    raise LineError(f"unknown line type {shown(kind)} (known: perception, utterance, reward, "
                    "correction, undo, end, note, frame, audio, media, span)")


def _bytes(msg: dict[str, Any], name: str) -> bytes:
    try:
        return base64.b64decode(_field(msg, name, str), validate=True)
    except (binascii.Error, ValueError):  # (ValueError: a character beyond ASCII)
        raise LineError(f"field '{name}' is not base64") from None


def _time(msg: dict[str, Any], name: str, required: bool = False) -> int | None:
    if name not in msg and not required:
        return None
    value = _field(msg, name, int)
    if not 0 <= value < 2**63:
        raise LineError(f"field '{name}' must be a time in ns in [0, 2**63)")
    return int(value)


def _note(session: Session, msg: dict[str, Any]) -> None:
    session.note(_field(msg, "text", str))


def _frame(session: Session, msg: dict[str, Any]) -> None:
    fmt = msg.get("format", "jpeg")
    if not isinstance(fmt, str):
        raise LineError("field 'format' has the wrong type")
    session.frame(_bytes(msg, "data"), fmt=fmt, capture_ns=_time(msg, "time_ns"))


def _audio(session: Session, msg: dict[str, Any]) -> None:
    channels = msg.get("channels", 1)
    if not isinstance(channels, int) or isinstance(channels, bool):
        raise LineError("field 'channels' has the wrong type")
    session.audio(_bytes(msg, "data"), sample_rate=_field(msg, "sample_rate", int),
                  channels=channels, capture_ns=_time(msg, "time_ns"))


def media_status(session: Session, msg: dict[str, Any], client: str = "") -> None:
    """Record a ``media`` line (a camera or microphone granted, refused, unavailable or
    stopped); the study station's pages send the same object (``client``: which page)."""
    medium, state = msg.get("medium"), msg.get("state")
    if medium not in ("camera", "microphone"):
        raise LineError(f"a medium is camera or microphone (got {shown(medium)})")
    if state not in ("granted", "refused", "unavailable", "stopped"):
        raise LineError(f"a medium's state is granted, refused, unavailable or stopped (got "
                        f"{shown(state)})")
    session.media_status(medium, state, device=_optional_text(msg, "device"),
                         encoding=_optional_text(msg, "encoding"),
                         detail=_optional_text(msg, "detail"), client=client)


def _span(session: Session, msg: dict[str, Any]) -> None:
    start, end = _time(msg, "start_ns", True), _time(msg, "end_ns", True)
    assert start is not None and end is not None
    session.speech_span(start, end)


_SIDE: Final[dict[str, Callable[[Session, dict[str, Any]], None]]] = {
    "note": _note, "frame": _frame, "audio": _audio, "media": media_status, "span": _span}


def _optional_text(msg: dict[str, Any], name: str) -> str:
    value = msg.get(name, "")
    if not isinstance(value, str):
        raise LineError(f"field '{name}' has the wrong type")
    return value


def shown(value: object, limit: int = 40) -> str:
    """A short repr of a value from a line (never the whole of a huge one)."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def ready_message(session: Session) -> dict[str, Any]:
    start = session.core.start
    return {"type": "ready", "file": str(session.path), "participant": start.participant,
            "learner": start.learner, "seed": start.seed}


def _reader(stream: IO[bytes]) -> Callable[[int], bytes]:
    fd = fd_of(stream)
    if fd is None:
        return getattr(stream, "read1", stream.read)
    return lambda n: read_ready(fd, n)


def read_lines(stream: IO[bytes], max_line: int = MAX_LINE) -> Iterator[bytes | None]:
    """The lines of ``stream`` without their newline, read :data:`CHUNK` bytes at a time
    (as soon as they arrive); None for a line longer than ``max_line`` bytes, whose rest
    is skipped up to its newline. Holds at most ``max_line + CHUNK`` bytes.

    A stream with a file descriptor (standard input) is read through it, by
    :func:`dalog.run.signals.read_ready`, so that SIGTERM ends a session waiting for the
    robot's next line; its own buffer is bypassed (give one nothing has been read from).
    Another stream (BytesIO) is read by its ``read1``."""
    read = _reader(stream)
    buf = bytearray()
    overlong = False
    while True:
        piece = read(CHUNK)
        if not piece:
            break
        start = 0
        while True:
            nl = piece.find(b"\n", start)
            end = len(piece) if nl < 0 else nl
            if not overlong:
                if len(buf) + end - start > max_line:
                    overlong = True
                    buf.clear()
                else:
                    buf += piece[start:end]
            if nl < 0:
                break
            yield None if overlong else bytes(buf)
            buf.clear()
            overlong = False
            start = nl + 1
    if overlong:
        yield None
    elif buf:
        yield bytes(buf)


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    keys = [k for k, _ in pairs]
    if len(set(keys)) != len(keys):
        dup = next(k for k in keys if keys.count(k) > 1)
        raise LineError(f"the key {shown(dup)} appears twice in one object (which one "
                        "counts would be a guess)")
    return dict(pairs)


_DUPLICATES: Final = json.JSONDecoder(object_pairs_hook=_no_duplicates)


def _decode(line: bytes) -> Any:
    """The JSON value of a line; LineError saying why it is not one (also for an object
    that repeats a key: JSON leaves it undefined, msgspec would keep the last)."""
    try:
        value = _decode_json(line)
    except msgspec.DecodeError as exc:
        why = "invalid UTF-8" if "UTF-8" in str(exc) else "not valid JSON"
        raise LineError(why) from None
    except msgspec.ValidationError as exc:  # e.g. an integer of a million digits
        raise LineError(f"not a JSON value dalog can hold: {exc}") from None
    except RecursionError:
        raise LineError("not valid JSON here: nested too deeply") from None
    if isinstance(value, dict) and (len(line) <= 4096 or line.count(b'":') > len(value)):
        # (a second parse, of a short line or one with more keys than it kept; msgspec
        # took the JSON, so only a repeated key is refused here)
        with contextlib.suppress(ValueError, RecursionError):
            _DUPLICATES.decode(line.decode("utf-8"))
    return value


def run(session: Session, lines: IO[bytes] | Iterable[bytes | str | None], out: IO[str]
        ) -> EndReason:
    """Drive ``session`` from ``lines`` (a binary stream, read with :func:`read_lines`, or
    the lines themselves) until an ``end`` line or end of input.

    Writes the ``ready`` line first. Every line gets its replies or an ``error`` object;
    no line ends the session except ``end`` and a failure of the recording itself (a
    fatal error object; the session is then over). Returns the end reason; the caller
    closes the session with it.
    """
    def send(obj: dict[str, Any]) -> None:
        out.write(_encode(obj).decode() + "\n")
        out.flush()

    send(ready_message(session))
    source: Iterable[bytes | str | None] = (
        read_lines(lines) if hasattr(lines, "read") else lines)  # type: ignore[arg-type]
    for number, raw in enumerate(source, start=1):
        if raw is None:
            send({"type": "error", "line": number,
                  "message": f"line longer than {MAX_LINE} bytes; the rest of it was discarded"})
            continue
        line = raw.encode("utf-8", "surrogateescape") if isinstance(raw, str) else raw
        line = line.strip()
        if not line:
            continue
        try:
            msg = _decode(line)
            if isinstance(msg, dict) and msg.get("type") == "end":
                return "completed"
            for reply in handle(session, msg):
                send(reply)
        except StorageError as exc:
            send({"type": "error", "line": number, "message": str(exc), "fatal": True})
            return "interrupted"
        except DalogError as exc:
            send({"type": "error", "line": number, "message": str(exc)})
        except Exception as exc:  # a bug in dalog: said, and the session goes on
            send({"type": "error", "line": number,
                  "message": f"internal error (a bug in dalog): {type(exc).__name__}: "
                             f"{shown(str(exc), 200)}"})
    return "interrupted" if session.core.awaiting_reward else "completed"


def end_message(session: Session, reason: EndReason) -> dict[str, Any]:
    return {"type": "end", "turns": max(session.core.answered, 0), "reason": reason,
            "file": str(session.path)}


def send_end(session: Session, reason: EndReason, out: IO[str]) -> None:
    out.write(_encode(end_message(session, reason)).decode() + "\n")
    out.flush()
