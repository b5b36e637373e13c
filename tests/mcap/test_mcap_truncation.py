"""A recording cut at any byte reads as a prefix of its events: never a half message, never
an exception other than dalog's own, one warning naming the file and the lost bytes."""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.records import Message as McapMessage
from mcap.stream_reader import breakup_chunk

from dalog import events as ev
from dalog import mcap as dalog_mcap
from dalog.errors import FileFormatError
from dalog.mcap import (
    ProtocolViolationWarning,
    RecordingWriter,
    UnfinishedRecordingWarning,
    open_recording,
)
from dalog.mcap import _writer as writer_module

from strategies import timed_streams


def _stream(n: int) -> list[tuple[ev.Event, int]]:
    world = ev.World(name="w", objects=("apple",), words=("apple", "tasty"), particles=("ka",),
                     true_pairs=(ev.Pair("apple", "tasty"),))
    out: list[tuple[ev.Event, int]] = [(ev.SessionStart(rng="dalog.rng.v2",
        seq=0, turn=0, learner="stepwise", params={"alpha": 0.5}, seed=1, world=world,
        participant="p", dalog_version="0"), 1)]
    for i in range(1, n):  # a valid session: turns of perception ... snapshot
        event: ev.Event
        turn, kind = (i - 1) // 5 + 1, (i - 1) % 5
        if kind == 0:
            event = ev.Perception(seq=i, turn=turn, object="apple", source="camera")
        elif kind == 1:
            event = ev.Utterance(seq=i, turn=turn, text="é" * i, word="apple", particle="ka",
                                 label="no")
        elif kind == 2:
            event = ev.Decision(seq=i, turn=turn, object="apple", word="apple", particle="ka",
                                blocks={"motion": ev.BlockChoice(
                                    state="ka", action="nod",
                                    probabilities={"nod": 0.5, "shake": 0.5}, draw=0.25)},
                                motion="nod", speech="yes")
        elif kind == 3:
            event = ev.Reward(seq=i, turn=turn, value=1, judged_turn=turn)
        else:
            event = ev.QSnapshot(seq=i, turn=turn, block="motion",
                                 states={"ka": {"nod": ev.ActionValue(q=i, p=0.5)}})
        out.append((event, 10 * i))
    return out


def _read(data: bytes) -> tuple[list[ev.Event], list[warnings.WarningMessage]]:
    """Read leniently (generated streams are any events in any order: framing, not
    meaning), the protocol warning filtered."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warnings.simplefilter("ignore", ProtocolViolationWarning)
        got = list(dalog_mcap.read_events(io.BytesIO(data), lenient=True))
    return got, list(caught)


def _check_cut(data: bytes, cut: int, events: list[ev.Event]) -> list[ev.Event]:
    """Read data[:cut]; asserts the guarantees and returns the events read."""
    if cut < 8:  # not even the magic: not a recording (never "0 messages, fine")
        with pytest.raises(FileFormatError):
            _read(data[:cut])
        return []
    try:
        got, caught = _read(data[:cut])
    except FileFormatError as exc:  # cut before its first whole message: no recording
        assert "no session start" in str(exc) or "bad" in str(exc), (cut, str(exc))
        return []
    assert got == events[: len(got)], f"cut at {cut}: not a prefix"
    if cut == len(data):
        assert caught == [] and got == events
    else:
        [warning] = caught
        assert warning.category is UnfinishedRecordingWarning
        trailing = open_recording(io.BytesIO(data[:cut])).trailing_bytes
        assert 0 <= trailing <= cut - 8
        assert f"{trailing} trailing bytes" in str(warning.message)
        assert "\n" not in str(warning.message)
    return got


def test_durable_file_cut_at_every_byte() -> None:
    """Each cut keeps every message whose chunk is complete (the writer's own byte counts
    after each flushed write are the oracle). Every byte around and between the chunks
    of the messages and in the footer; every 11th byte of the first chunk (every channel's
    schema: a cut there keeps nothing) and of the summary (a cut there keeps all)."""
    stream = _stream(9)
    buf = io.BytesIO()
    ends: list[int] = []
    with RecordingWriter(buf, mode="durable") as w:
        for event, t in stream:
            w.write(event, t)
            ends.append(len(buf.getbuffer()))
    data = buf.getvalue()
    events = [e for e, _ in stream]
    every = {*range(ends[0] - 200, ends[-1] + 200), *range(len(data) - 300, len(data) + 1)}
    for cut in sorted(every | set(range(0, len(data), 11))):
        got = _check_cut(data, cut, events)
        flushed = sum(1 for end in ends if end <= cut)
        # the SessionStart's metadata record follows its message within one write
        assert flushed <= len(got) <= flushed + 1, f"cut at {cut}: {len(got)} vs {flushed}"


def test_bulk_file_cut_at_every_byte(monkeypatch: pytest.MonkeyPatch) -> None:
    """Small chunks: each cut keeps exactly the messages of the complete chunks (mcap's
    chunk index of the whole file is the oracle); cuts in the summary keep everything."""
    monkeypatch.setattr(writer_module, "BULK_CHUNK_SIZE", 600)
    stream = _stream(12)
    buf = io.BytesIO()
    dalog_mcap.write_recording(buf, stream, mode="bulk")
    data = buf.getvalue()
    summary = make_reader(io.BytesIO(data)).get_summary()
    assert summary is not None and len(summary.chunk_indexes) >= 3
    chunk_ends = []
    count = 0
    for index in summary.chunk_indexes:
        f = io.BytesIO(data)
        f.seek(index.chunk_start_offset + 9)
        chunk = Chunk.read(ReadDataStream(f))
        count += sum(isinstance(r, McapMessage) for r in breakup_chunk(chunk))
        chunk_ends.append((index.chunk_start_offset + index.chunk_length, count))
    assert count == len(stream)
    events = [e for e, _ in stream]
    for cut in range(len(data) + 1):
        got = _check_cut(data, cut, events)
        expected = max([n for end, n in chunk_ends if end <= cut], default=0)
        assert len(got) == expected, f"cut at {cut}"


@pytest.mark.parametrize("mode", ["durable", "bulk"])
@settings(max_examples=60, deadline=None)
@given(stream=timed_streams(), fraction=st.floats(0.0, 1.0))
def test_any_stream_cut_anywhere_reads_as_a_prefix(
        mode: str, stream: list[tuple[ev.Event, int]], fraction: float) -> None:
    buf = io.BytesIO()
    dalog_mcap.write_recording(buf, stream, mode=mode)  # type: ignore[arg-type]
    data = buf.getvalue()
    _check_cut(data, round(fraction * len(data)), [e for e, _ in stream])


def test_unfinished_file_on_disk_names_the_file_and_warns_once(tmp_path: Path) -> None:
    stream = _stream(5)
    buf = io.BytesIO()
    dalog_mcap.write_recording(buf, stream, mode="durable")
    path = tmp_path / "cut.mcap"
    path.write_bytes(buf.getvalue()[:-100])
    rec = open_recording(path)
    assert not rec.finished and rec.trailing_bytes > 0
    with pytest.warns(UnfinishedRecordingWarning) as caught:
        got = list(dalog_mcap.read_messages(path))
    assert len(caught) == 1
    assert str(path) in str(caught[0].message)
    assert [m.event for m in got] == [e for e, _ in stream]  # the footer is all that is lost


def test_live_groups_cut_at_every_byte_are_whole_or_absent() -> None:
    """A live file of groups (an input and its derived events in one chunk) cut at any
    byte reads as whole groups only: never the input without its derived events."""
    from mcap_live_writer import groups

    session = groups(3, 4)
    buf = io.BytesIO()
    ends: list[tuple[int, int]] = []  # (bytes after the group, events so far)
    with RecordingWriter(buf, mode="durable") as w:
        for group in session:
            w.write_group(group)
            ends.append((len(buf.getbuffer()), w.messages_written))
    data = buf.getvalue()
    events = [e for g in session for e, _ in g]
    boundaries = {0, *(n for _, n in ends)}
    for cut in [*range(0, len(data), 7), len(data)]:
        got = _check_cut(data, cut, events)
        whole = max([n for end, n in ends if end <= cut], default=0)
        # whole groups only; a group counts once its chunk is whole (the SessionStart's
        # metadata record follows its chunk in the same write)
        assert len(got) in boundaries and len(got) >= whole, f"cut at {cut}: {len(got)}"
