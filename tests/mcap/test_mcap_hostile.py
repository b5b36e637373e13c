"""Hostile and damaged files: each is refused in one line before any large work (a zstd
bomb, JSON nested 5,000 deep, appended data, a foreign profile, an empty MCAP), a flipped
byte in a live file is an error and never a changed value, and an unfinished file with a
damaged record resynchronises on the next whole chunk and says what it skipped."""

from __future__ import annotations

import io
import os
import struct
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
import zstandard

from dalog import events as ev
from dalog.errors import FileFormatError, ProtocolError
from dalog.events import codec
from dalog.mcap import (
    MAGIC,
    EventValidationError,
    ProtocolViolationWarning,
    RecordingWriter,
    UnfinishedRecordingWarning,
    iter_records,
    limits,
    open_recording,
    read_events,
    recover,
    session_start,
    write_recording,
)
from dalog.mcap import _records as r
from dalog.reduce.check import lenient_reads

from mcap_live_writer import groups

PEAK_RSS = Path(__file__).resolve().parents[2] / "benchmarks" / "peak_rss.py"


def _head(profile: str = "dalog") -> bytes:
    return MAGIC + r.record(r.OP_HEADER, r.mcap_string(profile) + r.mcap_string("test"))


def _tail() -> bytes:
    """A data end (no CRC), a footer without summary, the magic."""
    return (r.record(r.OP_DATA_END, struct.pack("<I", 0))
            + r.record(r.OP_FOOTER, struct.pack("<QQI", 0, 0, 0)) + MAGIC)


def _schema_channel(cls: type[ev.Event], cid: int = 1) -> bytes:
    return (r.record(r.OP_SCHEMA, struct.pack("<H", cid) + r.mcap_string(ev.schema_name(cls))
                     + r.mcap_string("jsonschema") + struct.pack("<I", 2) + b"{}")
            + r.record(r.OP_CHANNEL, struct.pack("<HH", cid, cid) + r.mcap_string(
                ev.TOPICS[cls]) + r.mcap_string("json") + r.mcap_map({})))


def _message(data: bytes, cid: int = 1, t: int = 0) -> bytes:
    return r.PACK_MESSAGE(r.OP_MESSAGE, 22 + len(data), cid, 0, t, t) + data


def _chunk(stored: bytes, size: int, compression: str = "zstd", crc: int = 0) -> bytes:
    return r.record(r.OP_CHUNK, struct.pack("<QQQI", 0, 0, size, crc)
                    + r.mcap_string(compression) + struct.pack("<Q", len(stored)) + stored)


def _one_line_error(path: Path, *fragments: str) -> str:
    with warnings.catch_warnings(), pytest.raises(FileFormatError) as info:
        warnings.simplefilter("ignore")
        list(read_events(path))
    message = str(info.value)
    assert "\n" not in message and str(path) in message, message
    for fragment in fragments:
        assert fragment in message, message
    return message


def _refused_by_cli(path: Path, *fragments: str) -> None:
    proc = subprocess.run([sys.executable, "-m", "dalog", "info", str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and proc.stderr.strip().count("\n") == 0
    for fragment in fragments:
        assert fragment in proc.stderr


# ------------------------------------------------------------------ bombs and bounds


def _bomb(declared: int, inflated: int, *, content_size: bool) -> bytes:
    """A zstd frame of ``inflated`` zero bytes (streamed: never in memory here)."""
    compressor = zstandard.ZstdCompressor(level=3, write_content_size=content_size)
    out = io.BytesIO()
    with compressor.stream_writer(out, size=inflated if content_size else -1,
                                  closefd=False) as writer:
        block = bytes(1 << 20)
        for _ in range(inflated >> 20):
            writer.write(block)
    return out.getvalue()


@pytest.mark.parametrize(("declared", "content_size", "fragment"), [
    (2**31, True, "declares 2147483648 uncompressed bytes"),
    (1 << 20, True, "zstd frame holds 536870912 bytes, the chunk says 1048576"),
    (1 << 20, False, "chunk holds more than 1048576 bytes"),
], ids=["declared-huge", "frame-says-more", "frame-holds-more"])
def test_a_zstd_bomb_fails_fast_in_bounded_memory(
        tmp_path: Path, declared: int, content_size: bool, fragment: str) -> None:
    """A chunk that inflates to 512 MiB: refused by its declared size (over the limit), by
    the frame's own size, or once decompression passes the declared size, never
    decompressed whole: `dalog info` says so in one line, its peak RSS far below 512 MiB."""
    frame = _bomb(declared, 512 << 20, content_size=content_size)
    assert len(frame) < 300_000
    path = tmp_path / "bomb.mcap"
    path.write_bytes(_head() + _chunk(frame, declared) + _tail())
    _one_line_error(path, "bad chunk", fragment)
    # through benchmarks/peak_rss.py: a child's ru_maxrss would count this process too
    proc = subprocess.run([sys.executable, str(PEAK_RSS), sys.executable, "-m", "dalog",
                           "info", str(path)], capture_output=True, text=True, timeout=120)
    peak_kb, status = (int(x) for x in proc.stdout.split())
    assert status == 2 and fragment in proc.stderr and "Traceback" not in proc.stderr
    assert peak_kb < 250_000, f"peak RSS {peak_kb} kB"


def test_a_declared_chunk_size_over_the_limit_is_refused_before_decompressing(
        tmp_path: Path) -> None:
    path = tmp_path / "big.mcap"
    path.write_bytes(_head() + _chunk(b"\x00" * 16, limits.MAX_CHUNK_BYTES + 1) + _tail())
    _one_line_error(path, f"limit {limits.MAX_CHUNK_BYTES}")


def test_an_impossible_record_length_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "long.mcap"
    path.write_bytes(_head() + struct.pack("<BQ", r.OP_METADATA, 2**62) + b"x" * 100 + _tail())
    _one_line_error(path, f"byte {len(_head())}", "length 4611686018427387904")


def test_a_message_over_the_size_limit_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "huge.mcap"
    big = b'{"kind":"perception","object":"' + b"a" * limits.MAX_MESSAGE_BYTES + b'"}'
    path.write_bytes(_head() + _schema_channel(ev.Perception) + _message(big) + _tail())
    _one_line_error(path, "message of", f"limit {limits.MAX_MESSAGE_BYTES}")


def _deep(depth: int) -> bytes:
    start = codec.encode(ev.SessionStart(
        seq=0, turn=0, learner="stepwise", params={}, seed=1, rng="dalog.rng.v2",
        world=ev.World(name="w", objects=("apple",), words=("apple",), particles=("ka",),
                       true_pairs=()), participant="p", dalog_version="0"))
    nested = b'{"a":' * depth + b"1" + b"}" * depth
    return start.replace(b'"metadata":{}', b'"metadata":{"deep":' + nested + b"}")


@pytest.mark.parametrize("depth", [limits.MAX_JSON_DEPTH + 1, 5_000, 100_000])
def test_json_nested_thousands_deep_is_one_line(tmp_path: Path, depth: int) -> None:
    """A session start whose metadata nests deeper than the limit: one FileFormatError
    (not a RecursionError, not a crash), from the library and from `dalog info`."""
    data = _deep(depth)
    assert b'"metadata":{"deep"' in data
    path = tmp_path / "deep.mcap"
    path.write_bytes(_head() + _schema_channel(ev.SessionStart) + _message(data) + _tail())
    _one_line_error(path, "topic /session/start", "nested", f"limit {limits.MAX_JSON_DEPTH}")
    _refused_by_cli(path, "nested")


def test_the_writer_refuses_metadata_nested_too_deep(tmp_path: Path) -> None:
    nested: dict[str, object] = {}
    inner = nested
    for _ in range(5_000):
        inner["a"] = {}
        inner = inner["a"]  # type: ignore[assignment]
    start = msgspec_start(metadata=nested)
    with pytest.raises(EventValidationError, match="nested"):
        write_recording(tmp_path / "x.mcap", [(start, 0)])
    assert os.listdir(tmp_path) == []
    fine = msgspec_start(metadata={"a": {"b": [1, {"c": 2}]}})
    write_recording(tmp_path / "x.mcap", [(fine, 0)])
    assert session_start(tmp_path / "x.mcap") == fine


def msgspec_start(metadata: dict[str, object]) -> ev.SessionStart:
    return ev.SessionStart(
        seq=0, turn=0, learner="stepwise", params={}, seed=1, rng="dalog.rng.v2",
        world=ev.World(name="w", objects=("apple",), words=("apple",), particles=("ka",),
                       true_pairs=()), participant="p", dalog_version="0", metadata=metadata)


# ------------------------------------------------------------------ not dalog recordings


def _recording(tmp_path: Path, name: str = "a.mcap", seed: int = 1, turns: int = 5) -> Path:
    path = tmp_path / name
    write_recording(path, [e for g in groups(seed, turns) for e in g])
    return path


def test_appended_data_after_the_footer_is_an_error(tmp_path: Path) -> None:
    """A second recording appended to the first (cat a b > c), or any trailing bytes, is
    an error, not silently ignored."""
    a, b = _recording(tmp_path, "a.mcap", 1), _recording(tmp_path, "b.mcap", 2)
    both = tmp_path / "both.mcap"
    both.write_bytes(a.read_bytes() + b.read_bytes())
    _one_line_error(both, f"{b.stat().st_size} bytes after the end of the recording")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(a.read_bytes() + b"\n")
    _one_line_error(junk, "1 bytes after the end of the recording (appended data?)")
    _refused_by_cli(both, "appended")


def test_a_foreign_profile_is_not_a_dalog_recording(tmp_path: Path) -> None:
    path = tmp_path / "ros.mcap"
    path.write_bytes(_head("ros2") + _tail())
    with pytest.raises(FileFormatError, match=r"not a dalog recording: profile 'ros2'"):
        open_recording(path)
    _refused_by_cli(path, "not a dalog recording: profile 'ros2'")


def test_an_empty_mcap_is_not_a_dalog_recording(tmp_path: Path) -> None:
    """An MCAP with no profile and no messages says so; a dalog-profile file without a
    message (a writer opened and closed) is no recording either: it has no session start
    (issue 23, J: info read it as 'turns 0')."""
    foreign = tmp_path / "empty.mcap"
    foreign.write_bytes(_head("") + _tail())
    _one_line_error(foreign, "not a dalog recording", "without messages")
    ours = tmp_path / "ours.mcap"
    write_recording(ours, [])
    _one_line_error(ours, "no session start")
    with pytest.raises(FileFormatError, match="no session start"):
        session_start(ours)


def test_a_foreign_schema_names_itself_and_its_topic(tmp_path: Path) -> None:
    path = tmp_path / "foreign.mcap"
    schema = (r.record(r.OP_SCHEMA, struct.pack("<H", 1) + r.mcap_string("sensor_msgs/Imu")
                       + r.mcap_string("ros2msg") + struct.pack("<I", 0))
              + r.record(r.OP_CHANNEL, struct.pack("<HH", 1, 1) + r.mcap_string("/imu")
                         + r.mcap_string("cdr") + r.mcap_map({})))
    path.write_bytes(_head("") + schema + _message(b"\x00\x01") + _tail())
    _one_line_error(path, "not a dalog recording: schema 'sensor_msgs/Imu' on topic /imu")


# ------------------------------------------------------------------ live files: CRCs, resync


def _live_bytes(n_groups: int, *, close: bool) -> tuple[bytes, list[int]]:
    """A live file of the first groups of a session, and where each group's chunk starts."""
    buf = io.BytesIO()
    starts = []
    w = RecordingWriter(buf, mode="durable")
    for group in groups(7, 10)[:n_groups]:
        starts.append(len(buf.getbuffer()))
        w.write_group(group)
    if close:
        w.close()
    return buf.getvalue(), starts


def _read(data: bytes, lenient: bool = False
          ) -> tuple[list[ev.Event], list[warnings.WarningMessage]]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        return list(read_events(io.BytesIO(data), lenient=lenient)), list(caught)


def test_every_flipped_byte_of_a_closed_live_file_is_an_error() -> None:
    """Chunk CRCs, the data section CRC and the summary CRC cover every byte: flipping a
    bit of any byte (each bit position in turn) is a one-line FileFormatError, never a
    changed value. Every byte of the data section and of the summary's indexes, every
    5th byte of the summary's copies of the schemas (19 kB of the same records)."""
    data, _ = _live_bytes(6, close=True)
    original = [e for g in groups(7, 10)[:6] for e, _ in g]
    assert _read(data) == (original, [])
    schemas = next(rec for rec in iter_records(io.BytesIO(data))
                   if isinstance(rec, r.SummaryOffset) and rec.group_opcode == r.OP_SCHEMA)
    copies = range(schemas.group_start, schemas.group_start + schemas.group_length)
    positions = [p for p in range(len(data)) if p not in copies or p % 5 == 0]
    accepted = []
    for pos in positions:
        bit = 0x80 >> (pos % 8)
        flipped = bytearray(data)
        flipped[pos] ^= bit
        try:
            _read(bytes(flipped))
        except FileFormatError as exc:
            assert "\n" not in str(exc)
        else:
            accepted.append((pos, bit))
    assert accepted == []


def test_a_flipped_byte_in_an_unfinished_live_file_is_never_a_changed_value() -> None:
    """Without a footer a damaged group is found by its CRC: a strict reader refuses the
    file there (the rule 'whole'), or reads an unchanged prefix when only the torn tail
    was hit; a lenient one skips the group, reports it and reads the others unchanged."""
    data, _ = _live_bytes(6, close=False)
    original = [e for g in groups(7, 10)[:6] for e, _ in g]
    by_seq = {e.seq: e for e in original}
    for pos in range(8, len(data), 3):
        flipped = bytearray(data)
        flipped[pos] ^= 0x10
        try:
            strict, _ = _read(bytes(flipped))
        except (FileFormatError, ProtocolError) as exc:
            assert "\n" not in str(exc)
        else:
            assert strict == original[:len(strict)], f"strict: not a prefix, flip at {pos}"
        try:
            got, caught = _read(bytes(flipped), lenient=True)
        except FileFormatError:
            continue
        assert all(by_seq.get(e.seq) == e for e in got), f"changed value, flip at {pos}"
        assert [w for w in caught if w.category is UnfinishedRecordingWarning]
        if got != original:
            message = str(caught[-1].message)
            assert "skipped damaged bytes" in message or "trailing bytes" in message


def test_a_damaged_record_length_is_skipped_and_reading_resynchronises(tmp_path: Path) -> None:
    """An unfinished live file whose third chunk has a damaged length: the reader skips to
    the next whole chunk, reads every other group and names the bytes it skipped; recover
    reports the same lost range instead of silently truncating. A strict reader refuses the
    file at the gap (the rule 'whole'); strict recover keeps it up to there, and its copy
    reads (issue 23, C); a lenient recover copies past it, and its hole then breaks the
    protocol: refused, read leniently."""
    data, starts = _live_bytes(8, close=False)
    damaged = bytearray(data)
    damaged[starts[2] + 1:starts[2] + 9] = struct.pack("<Q", 2**40)
    path = tmp_path / "damaged.mcap"
    path.write_bytes(bytes(damaged))
    session = groups(7, 10)[:8]
    expected = [e for i, g in enumerate(session) if i != 2 for e, _ in g]
    with pytest.raises(ProtocolError, match=f"damaged bytes {starts[2]}-{starts[3]}"):
        _read(bytes(damaged))
    got, caught = _read(bytes(damaged), lenient=True)
    assert got == expected
    assert f"skipped damaged bytes {starts[2]}-{starts[3]}" in str(caught[-1].message)
    rec = open_recording(path)
    assert rec.skipped == [(starts[2], starts[3])] and rec.trailing_bytes == 0
    cut = recover(path, tmp_path / "cut.mcap")
    assert cut.stopped is not None and f"damaged bytes {starts[2]}-{starts[3]}" in cut.stopped
    assert list(read_events(tmp_path / "cut.mcap")) == [e for g in session[:2] for e, _ in g]
    with lenient_reads():
        report = recover(path, tmp_path / "fixed.mcap")
    assert report.lost == ((starts[2], starts[3]),)
    assert f"lost damaged bytes {starts[2]}-{starts[3]}" in report.line()
    with pytest.raises(ProtocolError, match="no decision in this turn to reward"):
        list(read_events(tmp_path / "fixed.mcap"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ProtocolViolationWarning)
        assert list(read_events(tmp_path / "fixed.mcap", lenient=True)) == expected
    cli = subprocess.run([sys.executable, "-m", "dalog", "recover", str(path), "-o",
                          str(tmp_path / "cli.mcap"), "--lenient"], capture_output=True,
                         text=True, timeout=60)
    assert cli.returncode == 0 and f"lost damaged bytes {starts[2]}-{starts[3]}" in cli.stdout
    cli = subprocess.run([sys.executable, "-m", "dalog", "recover", str(path), "-o",
                          str(tmp_path / "cli2.mcap")], capture_output=True, text=True,
                         timeout=60)
    assert cli.returncode == 0 and "stopped there, the rest dropped" in cli.stdout


def test_an_old_unchunked_live_file_resynchronises_on_the_next_message(tmp_path: Path) -> None:
    """Files written before chunked live files (one top-level record per message): a
    damaged message length skips that message only."""
    from mcap.writer import CompressionType, Writer

    stream = [e for g in groups(7, 10)[:6] for e in g]
    buf = io.BytesIO()
    w = Writer(buf, use_chunking=False, compression=CompressionType.NONE)
    w.start("dalog", "old")
    channels: dict[type[ev.Event], int] = {}
    offsets = []
    for event, t in stream:
        cls = type(event)
        if cls not in channels:
            sid = w.register_schema(ev.schema_name(cls), "jsonschema", b"{}")
            channels[cls] = w.register_channel(ev.TOPICS[cls], "json", sid)
        w.flush()  # type: ignore[no-untyped-call]
        offsets.append(len(buf.getbuffer()))
        w.add_message(channels[cls], t, codec.encode(event), t)
    w.flush()  # type: ignore[no-untyped-call]
    damaged = bytearray(buf.getvalue())  # unfinished: no summary, no footer
    victim = 9
    damaged[offsets[victim] + 1:offsets[victim] + 9] = struct.pack("<Q", 2**50)
    got, caught = _read(bytes(damaged), lenient=True)
    assert got == [e for i, (e, _) in enumerate(stream) if i != victim]
    assert "skipped damaged bytes" in str(caught[-1].message)
