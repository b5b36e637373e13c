"""Every writer path and every reader path of dalog.mcap agree: what one writes, each reads.

A new writer or reader is tested by adding it to :data:`WRITERS` or :data:`READERS`.
Protects, for each (writer, reader) pair on the same session (a simulated stepwise one
with splits and a policy change): the events read back are the events written, in write
order, field for field; the file is finished; mcap's own indexed reader (what Foxglove
and ``rerun mcap convert`` use) sees every message.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import pytest

from dalog import events as ev
from dalog.mcap import (
    Mode,
    RecordingWriter,
    indexed_message_count,
    iter_events,
    open_recording,
    write_recording,
)

from mcap_live_writer import groups

Timed = tuple[ev.Event, int]


def _session() -> list[list[Timed]]:
    return groups(5, 30)


def _writer(mode: Mode, *, fsync: bool = False, stream: bool = False
            ) -> Callable[[Path, list[list[Timed]]], None]:
    """A RecordingWriter of ``mode`` on the path or on a file opened on it: durable mode
    writes the session a group at a time (as a live session does), bulk mode an event at
    a time (as replay and simulate do)."""
    def write(path: Path, session: list[list[Timed]]) -> None:
        with contextlib.ExitStack() as stack:
            target = stack.enter_context(open(path, "wb")) if stream else path
            w = stack.enter_context(RecordingWriter(target, mode=mode, fsync=fsync))
            if mode == "durable":
                for group in session:
                    w.write_group(group)
            else:
                for event, t in (x for g in session for x in g):
                    w.write(event, t)
    return write


def _write_recording(path: Path, session: list[list[Timed]]) -> None:
    write_recording(path, (x for g in session for x in g))


#: name -> writes a session (its groups) to a path
WRITERS: dict[str, Callable[[Path, list[list[Timed]]], None]] = {
    "durable, path": _writer("durable"),
    "durable, path, fsync": _writer("durable", fsync=True),
    "durable, stream": _writer("durable", stream=True),
    "bulk, path": _writer("bulk"),
    "bulk, stream": _writer("bulk", stream=True),
    "write_recording": _write_recording,
}


class _Pipe(io.RawIOBase):
    """A stream that cannot seek or tell (a pipe, a socket)."""

    def __init__(self, data: bytes) -> None:
        self._inner = io.BytesIO(data)

    def readable(self) -> bool:
        return True

    def readinto(self, b: bytearray) -> int:  # type: ignore[override]
        return self._inner.readinto(b)

    def seekable(self) -> bool:
        return False


def _events_of_path(path: Path) -> Iterable[ev.Event]:
    return iter_events(path)


def _events_of_stream(path: Path) -> Iterator[ev.Event]:
    with open(path, "rb") as f:
        yield from iter_events(f)


def _events_of_pipe(path: Path) -> Iterable[ev.Event]:
    return iter_events(io.BufferedReader(_Pipe(path.read_bytes())))


def _events_of_messages(path: Path) -> Iterable[ev.Event]:
    return (m.event for m in open_recording(path).messages())


#: name -> every event of a recording file
READERS: dict[str, Callable[[Path], Iterable[ev.Event]]] = {
    "events, path": _events_of_path,
    "events, stream": _events_of_stream,
    "events, pipe": _events_of_pipe,
    "messages, path": _events_of_messages,
}


@pytest.fixture(scope="module")
def session() -> list[list[Timed]]:
    return _session()


@pytest.fixture(scope="module", params=sorted(WRITERS))
def written(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory,
            session: list[list[Timed]]) -> Path:
    path = tmp_path_factory.mktemp("paths") / "s.mcap"
    WRITERS[request.param](path, session)
    return path


@pytest.mark.parametrize("reader", sorted(READERS))
def test_every_reader_reads_what_every_writer_wrote(written: Path, reader: str,
                                                    session: list[list[Timed]]) -> None:
    assert list(READERS[reader](written)) == [e for g in session for e, _ in g]


def test_every_writer_finishes_its_file_for_the_indexed_reader(
        written: Path, session: list[list[Timed]]) -> None:
    rec = open_recording(written)
    list(rec.messages())
    assert rec.finished and rec.trailing_bytes == 0
    assert indexed_message_count(written) == sum(len(g) for g in session)


def test_the_session_exercises_what_must_round_trip(session: list[list[Timed]]) -> None:
    kinds = {type(e) for g in session for e, _ in g}
    assert {ev.SessionStart, ev.Perception, ev.Utterance, ev.Decision, ev.Reward,
            ev.QSnapshot, ev.StateSplit, ev.PolicyChange, ev.SessionEnd} <= kinds
