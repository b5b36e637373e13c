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
from dalog import mcap_io
from dalog.errors import FileFormatError
from dalog.mcap_io import RecordingWriter, UnfinishedRecordingWarning, open_recording

from strategies import timed_streams


def _stream(n: int) -> list[tuple[ev.Event, int]]:
    world = ev.World(name="w", objects=("apple",), words=("apple", "tasty"), particles=("ka",),
                     true_pairs=(ev.Pair("apple", "tasty"),))
    out: list[tuple[ev.Event, int]] = [(ev.SessionStart(rng="dalog.rng.v2",
        seq=0, turn=0, learner="stepwise", params={"a": 1}, seed=1, world=world,
        participant="p", dalog_version="0"), 1)]
    for i in range(1, n):
        event: ev.Event
        if i % 2:
            event = ev.Utterance(seq=i, turn=i, text="é" * i, word="apple", particle="ka",
                                 label="yes")
        else:
            event = ev.QSnapshot(seq=i, turn=i, block="motion",
                                 states={"ka": {"nod": ev.ActionValue(q=i, p=0.5)}})
        out.append((event, 10 * i))
    return out


def _read(data: bytes) -> tuple[list[ev.Event], list[warnings.WarningMessage]]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        got = list(mcap_io.read_events(io.BytesIO(data)))
    return got, list(caught)


def _check_cut(data: bytes, cut: int, events: list[ev.Event]) -> list[ev.Event]:
    """Read data[:cut]; asserts the guarantees and returns the events read."""
    if cut < 8:  # not even the magic: not a recording (never "0 messages, fine")
        with pytest.raises(FileFormatError):
            _read(data[:cut])
        return []
    got, caught = _read(data[:cut])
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
    """Each cut keeps every message whose record is complete (the writer's own byte counts
    after each flushed write are the oracle)."""
    stream = _stream(9)
    buf = io.BytesIO()
    ends: list[int] = []
    with RecordingWriter(buf, mode="durable") as w:
        for event, t in stream:
            w.write(event, t)
            ends.append(len(buf.getbuffer()))
    data = buf.getvalue()
    events = [e for e, _ in stream]
    for cut in range(len(data) + 1):
        got = _check_cut(data, cut, events)
        flushed = sum(1 for end in ends if end <= cut)
        # the SessionStart's metadata record follows its message within one write
        assert flushed <= len(got) <= flushed + 1, f"cut at {cut}: {len(got)} vs {flushed}"


def test_bulk_file_cut_at_every_byte(monkeypatch: pytest.MonkeyPatch) -> None:
    """Small chunks: each cut keeps exactly the messages of the complete chunks (mcap's
    chunk index of the whole file is the oracle); cuts in the summary keep everything."""
    monkeypatch.setattr(mcap_io, "BULK_CHUNK_SIZE", 600)
    stream = _stream(12)
    buf = io.BytesIO()
    mcap_io.write_recording(buf, stream, mode="bulk")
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
    mcap_io.write_recording(buf, stream, mode=mode)  # type: ignore[arg-type]
    data = buf.getvalue()
    _check_cut(data, round(fraction * len(data)), [e for e, _ in stream])


def test_unfinished_file_on_disk_names_the_file_and_warns_once(tmp_path: Path) -> None:
    stream = _stream(5)
    buf = io.BytesIO()
    mcap_io.write_recording(buf, stream, mode="durable")
    path = tmp_path / "cut.mcap"
    path.write_bytes(buf.getvalue()[:-100])
    rec = open_recording(path)
    assert not rec.finished and rec.trailing_bytes > 0
    with pytest.warns(UnfinishedRecordingWarning) as caught:
        got = list(mcap_io.read_messages(path))
    assert len(caught) == 1
    assert str(path) in str(caught[0].message)
    assert [m.event for m in got] == [e for e, _ in stream]  # the footer is all that is lost
