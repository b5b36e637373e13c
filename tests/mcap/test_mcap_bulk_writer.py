"""dalog's own bulk writer (dalog.mcap._chunks.ChunkWriter) against mcap's Writer: the same bytes
for the same calls, and files that mcap's readers, rerun and dalog read the same; its worker
thread (compression while the next chunk is built) changes nothing of that, nor of Ctrl-C.
Also: the writer's fast path refuses what the general path refuses.

The streams are of every kind in a cycle, the session start anywhere (framing, not
meaning): dalog reads them lenient, its protocol warning filtered."""

from __future__ import annotations

import io
import multiprocessing
import shutil
import subprocess
import sys
import warnings
import zlib
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
import zstandard
from hypothesis import HealthCheck, given, settings
from mcap.reader import make_reader
from mcap.records import Chunk, DataEnd, Footer, Statistics
from mcap.records import Message as McapMessage
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer

from dalog import events as ev
from dalog.events import codec
from dalog.mcap import (
    LIBRARY,
    PROFILE,
    SESSION_METADATA,
    EventValidationError,
    Message,
    ProtocolViolationWarning,
    RecordingWriter,
    SeqOrderError,
    WriterClosedError,
    read_messages,
    write_recording,
)
from dalog.mcap import _writer as writer_module
from dalog.mcap._source import Source
from dalog.mcap._writer import session_metadata

from interrupting import InterruptingStream, default_sigint  # noqa: F401
from strategies import timed_streams

RERUN = shutil.which("rerun") or (
    str(Path(sys.executable).with_name("rerun"))
    if Path(sys.executable).with_name("rerun").exists() else None)

OBJECTS = ("apple", "banana")
WORDS = ("apple", "banana", "tasty")


def _world() -> ev.World:
    return ev.World(name="w", objects=OBJECTS, words=WORDS, particles=("ka", "ne"),
                    true_pairs=(ev.Pair("apple", "apple"),))


def _start(seq: int = 0) -> ev.SessionStart:
    return ev.SessionStart(rng="dalog.rng.v2",
        seq=seq, turn=0, learner="stepwise", params={"alpha": 0.5, "n": 2},
                           seed=3, world=_world(), participant="p", dalog_version="test")


def _session(n: int, start_at: int = 0) -> list[tuple[ev.Event, int]]:
    """n events of every kind but the session end, the session start at position
    ``start_at`` (so its metadata record can come after chunks), log times not monotonic."""
    out: list[tuple[ev.Event, int]] = []
    for i in range(n):
        turn = i // 5 + 1
        t = 1_700_000_000_000_000_000 + i * 1_000_000 - (i % 3) * 1_500_000
        event: ev.Event
        if i == start_at:
            event = _start(i)
        elif i % 5 == 0:
            event = ev.Perception(seq=i, turn=turn, object=OBJECTS[i % 2], source="camera",
                                  confidence=0.5)
        elif i % 5 == 1:
            event = ev.Utterance(seq=i, turn=turn, text=f"é{i}", word=WORDS[i % 3],
                                 particle="ka", label="yes")
        elif i % 5 == 2:
            block = ev.BlockChoice(state="ka_yes", action="nod",
                                   probabilities={"nod": 0.25, "shake": 0.75}, draw=0.5)
            event = ev.Decision(seq=i, turn=turn, object="apple", word="apple",
                                particle="ka", blocks={"motion": block}, motion="nod",
                                speech="yes")
        elif i % 5 == 3:
            event = ev.Reward(seq=i, turn=turn, value=1, judged_turn=turn)
        else:
            event = ev.QSnapshot(seq=i, turn=turn, block="motion", states={
                s: {"nod": ev.ActionValue(q=i / 7, p=0.5), "shake": ev.ActionValue(q=-i, p=0.5)}
                for s in ("ka", "ka_yes", "ka_no")})
        out.append((event, t))
    return out


def _read(source: Source) -> list[Message]:
    """dalog's messages of a framing test's stream (not a protocol-valid one: lenient)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ProtocolViolationWarning)
        return list(read_messages(source, lenient=True))


def _dalog_bytes(stream: list[tuple[ev.Event, int]], target: io.BytesIO | None = None) -> bytes:
    buf = target if target is not None else io.BytesIO()
    write_recording(buf, stream, mode="bulk")
    return buf.getvalue()


def _mcap_bytes(stream: list[tuple[ev.Event, int]], chunk_size: int,
                target: io.BytesIO | None = None) -> bytes:
    """The same calls as RecordingWriter's bulk mode, made on mcap's own Writer."""
    buf = target if target is not None else io.BytesIO()
    w = Writer(buf, chunk_size=chunk_size, compression=CompressionType.ZSTD,
               index_types=IndexType.ALL, enable_data_crcs=True)
    w.start(profile=PROFILE, library=LIBRARY)
    channels: dict[type[ev.Event], int] = {}
    for event, t in stream:
        cls = type(event)
        if cls not in channels:
            sid = w.register_schema(ev.schema_name(cls), "jsonschema", codec.schema_bytes(cls))
            channels[cls] = w.register_channel(ev.TOPICS[cls], "json", sid)
        w.add_message(channels[cls], t, codec.encode(event), t, event.seq & 0xFFFFFFFF)
        if isinstance(event, ev.SessionStart):
            w.add_metadata(SESSION_METADATA, session_metadata(event))
    w.finish()  # type: ignore[no-untyped-call]
    return buf.getvalue()


@pytest.fixture(params=[writer_module.BULK_CHUNK_SIZE, 4096, 700, 1], ids=lambda n: f"chunk{n}")
def chunk_size(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> int:
    size: int = request.param
    monkeypatch.setattr(writer_module, "BULK_CHUNK_SIZE", size)
    return size


@pytest.mark.parametrize(("n", "start_at"), [(0, 0), (1, 0), (7, 0), (400, 0), (400, 250)])
def test_the_bytes_are_mcaps(chunk_size: int, n: int, start_at: int) -> None:
    """Byte for byte what mcap's Writer writes: one chunk, many chunks (compressed on the
    worker thread), a chunk per message, no message at all, metadata after chunks."""
    stream = _session(n, start_at)
    assert _dalog_bytes(stream) == _mcap_bytes(stream, chunk_size)


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(stream=timed_streams(max_size=30))
def test_any_stream_gives_mcaps_bytes(chunk_size: int, stream: list[tuple[ev.Event, int]]
                                      ) -> None:
    assert _dalog_bytes(stream) == _mcap_bytes(stream, chunk_size)


def test_offsets_count_from_where_the_stream_was() -> None:
    """A stream that already holds bytes: the offsets are positions in it, as mcap's."""
    stream = _session(300)
    ours, theirs = io.BytesIO(), io.BytesIO()
    for buf in (ours, theirs):
        buf.write(b"prefix bytes")
    _dalog_bytes(stream, ours)
    _mcap_bytes(stream, writer_module.BULK_CHUNK_SIZE, theirs)
    assert ours.getvalue() == theirs.getvalue()


def test_the_same_events_give_the_same_bytes(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(writer_module, "BULK_CHUNK_SIZE", 2000)
    stream = _session(3000)
    first = _dalog_bytes(stream)
    assert all(_dalog_bytes(stream) == first for _ in range(3))


def footer_at(data: bytes) -> int:
    """Where the summary starts (the footer's summary_start field), i.e. after DataEnd."""
    start = int.from_bytes(data[-8 - 20:-8 - 12], "little")
    return start if start else len(data) - 8 - 29


def _records(data: bytes, emit_chunks: bool = False) -> list[Any]:
    return list(StreamReader(io.BytesIO(data), validate_crcs=True,
                             emit_chunks=emit_chunks).records)


def test_records_and_summary_field_by_field(chunk_size: int) -> None:
    """Decoded by mcap: the same records and summary as mcap's file; statistics, chunk
    CRCs, chunk indexes and summary offsets right by themselves too."""
    stream = _session(500, 3)
    ours, theirs = _dalog_bytes(stream), _mcap_bytes(stream, chunk_size)
    assert _records(ours) == _records(theirs)
    assert _records(ours, emit_chunks=True) == _records(theirs, emit_chunks=True)
    summaries = [make_reader(io.BytesIO(d), validate_crcs=True).get_summary()
                 for d in (ours, theirs)]
    assert summaries[0] is not None and summaries[1] is not None
    for field in ("schemas", "channels", "statistics", "chunk_indexes", "metadata_indexes",
                  "attachment_indexes"):
        assert getattr(summaries[0], field) == getattr(summaries[1], field), field
    stats = summaries[0].statistics
    assert isinstance(stats, Statistics)
    assert stats.message_count == len(stream)
    assert stats.message_start_time == min(t for _, t in stream)
    assert stats.message_end_time == max(t for _, t in stream)
    channels = summaries[0].channels
    by_topic_schema = Counter((ev.TOPICS[type(e)], ev.schema_name(type(e))) for e, _ in stream)
    assert {(channels[c].topic, summaries[0].schemas[channels[c].schema_id].name): n
            for c, n in stats.channel_message_counts.items()} == by_topic_schema
    assert (stats.schema_count, stats.channel_count, stats.metadata_count) == (6, 6, 1)
    assert stats.chunk_count == len(summaries[0].chunk_indexes)

    records = _records(ours, emit_chunks=True)
    chunks = [r for r in records if isinstance(r, Chunk)]
    assert len(chunks) == stats.chunk_count
    for chunk, index in zip(chunks, summaries[0].chunk_indexes, strict=True):
        data = zstandard.ZstdDecompressor().decompress(chunk.data)
        assert len(data) == chunk.uncompressed_size == index.uncompressed_size
        assert zlib.crc32(data) == chunk.uncompressed_crc != 0
        assert ours[index.chunk_start_offset] == 0x06  # a chunk record starts there
    [data_end] = [r for r in records if isinstance(r, DataEnd)]
    # as mcap's Writer(enable_data_crcs=True): every byte before the data end
    data_end_at = ours.rindex(b"\x0f\x04\x00\x00\x00\x00\x00\x00\x00", 0, footer_at(ours))
    assert data_end.data_section_crc == zlib.crc32(ours[:data_end_at]) != 0
    footer = records[-1]
    assert isinstance(footer, Footer) and footer.summary_crc != 0
    assert footer.summary_offset_start > footer.summary_start > 0
    offsets = make_reader(io.BytesIO(ours)).get_summary()
    assert offsets is not None and len(offsets.chunk_indexes) == stats.chunk_count


def test_mcaps_readers_and_dalogs_see_the_messages_in_write_order(tmp_path: Path) -> None:
    stream = _session(2000, 11)
    path = tmp_path / "bulk.mcap"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(writer_module, "BULK_CHUNK_SIZE", 5000)
        write_recording(path, stream)
    expected = [(codec.encode(e), t) for e, t in stream]
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        got = [(m.data, m.log_time) for _, _, m in reader.iter_messages(log_time_order=False)]
        assert got == expected
        by_time = [(m.data, m.log_time) for _, _, m in reader.iter_messages()]
        assert sorted(by_time, key=lambda x: x[1]) == by_time
        assert sorted(by_time) == sorted(expected)
        [metadata] = list(reader.iter_metadata())
        assert metadata.name == SESSION_METADATA
    with open(path, "rb") as f:
        streamed = [(r.data, r.log_time) for r in StreamReader(f, validate_crcs=True).records
                    if isinstance(r, McapMessage)]
    assert streamed == expected
    assert [(m.event, m.log_time_ns) for m in _read(path)] == stream
    if RERUN is None:
        pytest.skip("rerun binary not installed: rerun mcap check not run")
    check = subprocess.run([RERUN, "mcap", "check", str(path)], capture_output=True,
                           text=True, timeout=120)
    assert check.returncode == 0, check.stdout + check.stderr


def test_a_raw_stream_target_is_left_open(tmp_path: Path) -> None:
    """A raw (unbuffered) stream is written through a buffer that is detached at close."""
    path = tmp_path / "raw.mcap"
    stream = _session(50)
    with open(path, "wb", buffering=0) as raw:
        with RecordingWriter(raw, mode="bulk") as w:
            for event, t in stream:
                w.write(event, t)
        assert not raw.closed
        raw.write(b"")
    assert path.read_bytes() == _mcap_bytes(stream, writer_module.BULK_CHUNK_SIZE)


def _write_in_child(queue: Any) -> None:
    queue.put(_dalog_bytes(_session(2000)))


@pytest.mark.skipif(sys.platform == "win32", reason="fork")
def test_a_forked_child_gets_its_own_worker(monkeypatch: pytest.MonkeyPatch) -> None:
    """The worker thread does not survive a fork: the child starts one of its own (and
    inherits the small chunk size)."""
    monkeypatch.setattr(writer_module, "BULK_CHUNK_SIZE", 3000)
    expected = _dalog_bytes(_session(2000))  # the parent's worker is running now
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_write_in_child, args=(queue,))
    child.start()
    got = queue.get(timeout=60)
    child.join(timeout=60)
    assert child.exitcode == 0 and got == expected


@pytest.mark.usefixtures("default_sigint")
@pytest.mark.parametrize("at_write", [3, 4, 5, 8, 13, 21])
def test_ctrl_c_with_chunks_in_flight_finishes_a_whole_file(
        monkeypatch: pytest.MonkeyPatch, at_write: int) -> None:
    """Small chunks, so that one is being compressed when the SIGINT lands: the message is
    completed, the with block finishes the file, every message counted is there."""
    monkeypatch.setattr(writer_module, "BULK_CHUNK_SIZE", 800)
    target = InterruptingStream(at_write)
    stream = _session(300)
    written = []
    with pytest.raises(KeyboardInterrupt), RecordingWriter(target, mode="bulk") as w:
        for event, t in stream:
            w.write(event, t)
            written.append((event, t))
    summary = make_reader(io.BytesIO(target.getvalue()), validate_crcs=True).get_summary()
    assert summary is not None and summary.statistics is not None
    got = [(m.event, m.log_time_ns) for m in _read(io.BytesIO(target.getvalue()))]
    assert summary.statistics.message_count == len(got)
    assert got[: len(written)] == written and len(got) in (len(written), len(written) + 1)


# ------------------------------------------------------------------ the fast path of write()


def test_the_fast_path_is_what_writes_most_events(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: Counter[str] = Counter()
    general = RecordingWriter._write

    def counting(self: RecordingWriter, event: ev.Event, log_time_ns: int) -> None:
        calls[type(event).__name__] += 1
        general(self, event, log_time_ns)

    monkeypatch.setattr(RecordingWriter, "_write", counting)
    stream = _session(2000)
    assert _dalog_bytes(stream) == _mcap_bytes(stream, writer_module.BULK_CHUNK_SIZE)
    assert sum(calls.values()) < 100, calls


@pytest.mark.parametrize("mode", ["bulk", "durable"])
def test_refusals_after_many_valid_events_of_the_same_type(mode: str) -> None:
    """Once a type goes through the fast path, its invalid events are still refused, and
    so are bad seqs, log times and writes after close; nothing of them is written."""
    stream = _session(200)
    buf = io.BytesIO()
    w = RecordingWriter(buf, mode=mode)  # type: ignore[arg-type]
    for event, t in stream:
        w.write(event, t)
    seq = len(stream)
    state = {"ka": {"nod": ev.ActionValue(q=0.5, p=0.5)}}
    bad: list[Any] = [
        ev.QSnapshot(seq=seq, turn=1, block="motion", states={"Ka": state["ka"]}),
        ev.QSnapshot(seq=seq, turn=1, block="motion",
                     states={"ka": {"nod": ev.ActionValue(q=float("nan"), p=0.5)}}),
        ev.QSnapshot(seq=seq, turn=1, block="motion",
                     states={"ka": {"nod": ev.ActionValue(q=0.5, p=1.5)}}),
        ev.QSnapshot(seq=seq, turn=1, block="motion",
                     states={"ka": {"nod": {"q": 0.5, "p": 0.5, "x": 1}}}),  # type: ignore[dict-item]
        ev.QSnapshot(seq=seq, turn=1, block="Motion", states=state),
        ev.QSnapshot(seq=seq, turn=-1, block="motion", states=state),
        ev.Perception(seq=seq, turn=1, object="apple", source="camera", confidence=2.0),
        ev.Perception(seq=seq, turn=1, object="apple!", source="camera"),
        ev.Perception(seq=seq, turn=1, object="apple", source="radar"),  # type: ignore[arg-type]
        ev.Reward(seq=seq, turn=1, value=2, judged_turn=1),  # type: ignore[arg-type]
        ev.Decision(seq=seq, turn=1, object="apple", word="apple", particle="ka",
                    blocks={"motion": ev.BlockChoice(state="ka_", action="nod",
                                                     probabilities={}, draw=0.5)},
                    motion="nod", speech="yes"),
    ]
    for event in bad:
        with pytest.raises(EventValidationError):
            w.write(event, 1)
    with pytest.raises(SeqOrderError):
        w.write(ev.Reward(seq=seq - 1, turn=1, value=1, judged_turn=1), 1)
    for log_time in (-1, 2**64, 1.0, True):
        with pytest.raises(EventValidationError):
            w.write(ev.Reward(seq=seq, turn=1, value=1, judged_turn=1), log_time)  # type: ignore[arg-type]
    last = ev.QSnapshot(seq=seq, turn=1, block="newblock",
                        states={"new_state": {"act": ev.ActionValue(q=1.0, p=1.0)}})
    w.write(last, 5)  # new names: valid, through the check path
    w.close()
    with pytest.raises(WriterClosedError):
        w.write(ev.Reward(seq=seq + 1, turn=1, value=1, judged_turn=1), 1)
    buf.seek(0)
    assert [(m.event, m.log_time_ns) for m in _read(buf)] == [*stream, (last, 5)]
