"""Rerun recordings of dalog sessions: one recording per session (and its compared one).

A recording has application id ``dalog``, a fresh recording id, the name
``participant · file`` and two timelines, ``turn`` (sequence) and ``time`` (the MCAP log
time). :func:`log_session` folds a whole session and sends it in columns, a block of
turns at a time (:class:`~dalog.view.sinks.Columns`): the messages are a stream, and
what is held is one block, whatever the length of the session.
"""

from __future__ import annotations

import uuid
from collections.abc import Iterable
from typing import Any, Final

import rerun as rr

from dalog import events as ev
from dalog.view._fold import Fold
from dalog.view._text import teacher_name
from dalog.view.layout import Layout
from dalog.view.sinks import Columns
from dalog.view.style import TextMode, shown_text

APPLICATION_ID: Final = "dalog"
Message = tuple[ev.Event, int]  # (event, MCAP log time in ns)


def new_recording(name: str, *, recording_id: str | None = None) -> rr.RecordingStream:
    """A recording stream of application ``dalog`` (no sink yet: add one before logging)."""
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id or uuid.uuid4().hex,
                             send_properties=True)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    rec.send_recording_name(name)
    return rec


def recording_name(start: ev.SessionStart | None, file: str,
                   mode: TextMode = TextMode.native) -> str:
    """``participant · file`` (either alone when the other is unknown)."""
    parts = [p for p in ((start.participant if start else ""), file) if p]
    return shown_text(" · ".join(parts), mode) or "dalog session"


def send_properties(rec: rr.RecordingStream, start: ev.SessionStart, file: str,
                    mode: TextMode = TextMode.native, *, prefix: str = "session") -> None:
    """The session's who/what and parameters as the recording's properties."""
    teacher = start.metadata.get("teacher")
    session: dict[str, Any] = {k: shown_text(v, mode) for k, v in {
        "participant": start.participant, "learner": start.learner, "seed": str(start.seed),
        "file": file, "teacher": teacher_name(teacher) if teacher else "human",
        "experiment": start.experiment, "operator": start.operator}.items()}
    rec.send_property(prefix, rr.AnyValues(**session))
    params: dict[str, Any] = {k: shown_text(v, mode) if isinstance(v, str) else v
                              for k, v in start.params.items()}
    if params:
        rec.send_property(f"{prefix}.params" if prefix != "session" else "params",
                          rr.AnyValues(**params))


def log_session(rec: rr.RecordingStream, messages: Iterable[Message], *, file: str = "",
                mode: TextMode = TextMode.native, role: str = "",
                block_turns: int | None = None, block_points: int | None = None) -> Layout:
    """Fold a whole session into ``rec`` in columns; returns its layout for the blueprint.

    ``role`` (e.g. "replay"): log it as the compared session, under ``/compare``.
    Sent in blocks of ``block_turns`` turns or ``block_points`` points (default:
    :data:`~dalog.view.sinks.BLOCK_TURNS`, :data:`~dalog.view.sinks.BLOCK_POINTS`), each
    as a Perception opens a turn: no reward before it can be undone any more, so no
    point sent is ever taken back. Pure apart from what is sent to ``rec`` (whose sink
    the caller chose).
    """
    sink = Columns(rec, mode, block_turns=block_turns, block_points=block_points)
    fold = Fold(sink, file=file, mode=mode, prefix="/compare" if role else "", role=role)
    first = True
    for e, t in messages:
        if first and not role:
            rec.send_recording_start_time_nanos(t)
        first = False
        if isinstance(e, ev.SessionStart):
            if role:
                send_properties(rec, e, file, mode, prefix=role)
            else:
                rec.send_recording_name(recording_name(e, file, mode))
                send_properties(rec, e, file, mode)
        elif isinstance(e, ev.Perception) and sink.full():
            sink.send()
        fold.feed(e, t)
    fold.finish()
    sink.send()
    return fold.layout
