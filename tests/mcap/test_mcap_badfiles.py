"""Files dalog must refuse: one-line FileFormatError naming the file (and topic, offset),
never another exception, and recover() writes nothing for them.

Every file here is a valid recording (it starts with a session start and follows the turn
protocol) up to the framing error it is made for, so the error is the framing's, not the
meaning check's (:mod:`dalog.reduce.check`); a framing error in the first event that
breaks the protocol wins over the protocol check."""

from __future__ import annotations

import io
import os
import re
import warnings
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.writer import CompressionType, Writer

from dalog import events as ev
from dalog.errors import DalogError, FileFormatError, OutputExistsError, ProtocolError
from dalog.events import codec
from dalog.learners import make_start
from dalog.mcap import (
    MAGIC,
    ProtocolViolationWarning,
    open_recording,
    read_events,
    recover,
    session_start,
    write_recording,
)
from dalog.reduce.check import RULES

PERCEPTION = b'{"kind":"perception","object":"apple","source":"camera","seq":%d,"turn":1}'
BAD_PROBABILITY = (b'{"kind":"perception","object":"apple","source":"camera",'
                   b'"confidence":2.0,"seq":2,"turn":1}')
#: a valid session start (seq 0, the default world): what a recording starts with
START_EVENT = make_start("stepwise", None, seed=1, world=None, participant="p")
START = (ev.TOPICS[ev.SessionStart], "dalog.SessionStart", codec.encode(START_EVENT))


def _raw(path: Path, messages: list[tuple[str, str, bytes]], *, chunked: bool = False,
         schema_encoding: str = "jsonschema", message_encoding: str = "json") -> Path:
    """Write (topic, schema name, data) messages with raw mcap, no dalog involved."""
    with open(path, "wb") as f:
        w = Writer(f, use_chunking=chunked, compression=CompressionType.ZSTD)
        w.start("dalog", "test")
        channels: dict[tuple[str, str], int] = {}
        for i, (topic, schema, data) in enumerate(messages):
            if (topic, schema) not in channels:
                sid = w.register_schema(schema, schema_encoding, b"{}")
                channels[topic, schema] = w.register_channel(topic, message_encoding, sid)
            w.add_message(channels[topic, schema], i, data, i)
        w.finish()  # type: ignore[no-untyped-call]
    return path


def _read_all(path: Path | io.BytesIO) -> list[ev.Event]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return list(read_events(path))


def _refused(path: Path, *fragments: str) -> FileFormatError:
    """Reading path raises one FileFormatError naming the file and the fragments; recover
    writes nothing (not even a temporary file)."""
    with pytest.raises(FileFormatError) as info:
        _read_all(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message
    for fragment in fragments:
        assert fragment in message, message
    out = path.parent / "out" / "recovered.mcap"
    out.parent.mkdir(exist_ok=True)
    with pytest.raises(FileFormatError):
        recover(path, out)
    assert os.listdir(out.parent) == []
    return info.value


def test_empty_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.mcap"
    path.write_bytes(b"")
    assert "empty" in str(_refused(path))


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(FileFormatError, match=r"missing\.mcap"):
        open_recording(tmp_path / "missing.mcap")


@pytest.mark.parametrize("size", [1, 7, 8, 100, 5000])
def test_random_bytes(tmp_path: Path, size: int) -> None:
    path = tmp_path / "random.mcap"
    path.write_bytes(os.urandom(size))
    assert "byte 0" in str(_refused(path)) or size < 8


def test_text_file_is_not_mcap(tmp_path: Path) -> None:
    path = tmp_path / "notes.mcap"
    path.write_text("kind,seq\nperception,1\n")
    _refused(path, "not an MCAP file", "byte 0")


@pytest.mark.parametrize("chunked", [False, True])
def test_unknown_schema(tmp_path: Path, chunked: bool) -> None:
    path = _raw(tmp_path / "x.mcap", [("/perception", "foo.Perception", PERCEPTION % 1)],
                chunked=chunked)
    _refused(path, "not a dalog recording: schema 'foo.Perception' on topic /perception",
             "byte ")


@pytest.mark.parametrize("chunked", [False, True])
def test_message_failing_validation(tmp_path: Path, chunked: bool) -> None:
    """A probability of 2.0, written with raw mcap: the file, topic, offset and the field."""
    path = _raw(tmp_path / "x.mcap", [START,
                                      ("/perception", "dalog.Perception", PERCEPTION % 1),
                                      ("/perception", "dalog.Perception", BAD_PROBABILITY)],
                chunked=chunked)
    error = _refused(path, "topic /perception", "byte ", "$.confidence")
    assert "dalog.Perception" in str(error)


def test_the_messages_before_a_bad_one_are_read_first(tmp_path: Path) -> None:
    path = _raw(tmp_path / "x.mcap", [START,
                                      ("/perception", "dalog.Perception", PERCEPTION % 1),
                                      ("/perception", "dalog.Perception", b"{not json")])
    events = read_events(path)
    assert next(events) == START_EVENT
    assert next(events) == ev.Perception(seq=1, turn=1, object="apple", source="camera")
    with pytest.raises(FileFormatError, match="topic /perception"):
        next(events)


@pytest.mark.parametrize(("messages", "kwargs", "fragment"), [
    ([("/utterance", "dalog.Perception", PERCEPTION % 1)], {}, "belongs on topic /perception"),
    ([("/perception", "dalog.Perception", PERCEPTION % 1)], {"message_encoding": "cbor"},
     "message encoding 'cbor'"),
    ([("/perception", "dalog.Perception", PERCEPTION % 1)], {"schema_encoding": "protobuf"},
     "encoding 'protobuf'"),
    ([START, ("/perception", "dalog.Perception", PERCEPTION % 2),
      ("/perception", "dalog.Perception", PERCEPTION % 2)], {}, "seq 2 after seq 2"),
    ([("/perception", "dalog.Perception", b'{"kind":"utterance","seq":1,"turn":1}')], {},
     "topic /perception"),
])
def test_files_that_break_dalogs_conventions(
        tmp_path: Path, messages: list[tuple[str, str, bytes]], kwargs: dict[str, str],
        fragment: str) -> None:
    _refused(_raw(tmp_path / "x.mcap", messages, **kwargs), fragment)  # type: ignore[arg-type]


def test_session_start_must_be_the_first_event(tmp_path: Path) -> None:
    path = _raw(tmp_path / "x.mcap", [("/perception", "dalog.Perception", PERCEPTION % 1)])
    # the meaning check refuses it first (rule 'start'); read leniently, it has no start
    with pytest.raises(ProtocolError, match=re.escape(RULES["start"])):
        session_start(path)
    with pytest.warns(ProtocolViolationWarning, match=re.escape(RULES["start"])), \
            pytest.raises(FileFormatError, match="first event is perception"):
        session_start(path, lenient=True)
    empty = _raw(tmp_path / "empty.mcap", [])
    with pytest.raises(FileFormatError, match="no session start"):
        session_start(empty)


# ------------------------------------------------------------------ fuzzing


def _valid_file(mode: str) -> bytes:
    """Six messages of a valid recording: its start, one turn and a Q snapshot."""
    world = ev.World(name="w", objects=("apple",), words=("apple",), particles=("ka",),
                     true_pairs=())
    stream: list[tuple[ev.Event, int]] = [
        (make_start("switching", {"alpha": 0.5}, seed=2, world=world, participant="p"), 0),
        (ev.Perception(seq=1, turn=1, object="apple", source="camera"), 1),
        (ev.Utterance(seq=2, turn=1, text="ringo da ka", word="apple", particle="ka",
                      label="no"), 2),
        (ev.Decision(seq=3, turn=1, object="apple", word="apple", particle="ka", blocks={
            "speech": ev.BlockChoice(state="ka", action="no",
                                     probabilities={"yes": 0.25, "no": 0.75}, draw=0.5)},
            motion="shake", speech="no"), 3),
        (ev.Reward(seq=4, turn=1, value=1, judged_turn=1), 4),
        (ev.QSnapshot(seq=5, turn=1, block="speech", states={
            "ka": {"yes": ev.ActionValue(q=1, p=0.25), "no": ev.ActionValue(q=-1, p=0.75)}}),
         5),
    ]
    buf = io.BytesIO()
    write_recording(buf, stream, mode=mode)  # type: ignore[arg-type]
    return buf.getvalue()


VALID = {mode: _valid_file(mode) for mode in ("durable", "bulk")}


def _only_dalog_errors(data: bytes) -> None:
    try:
        rec = open_recording(io.BytesIO(data))
        rec.metadata()
        _read_all(io.BytesIO(data))
    except DalogError as exc:
        assert isinstance(exc, FileFormatError) and "\n" not in str(exc)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mode=st.sampled_from(["durable", "bulk"]),
       edits=st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)),
                      min_size=1, max_size=4))
def test_corrupted_bytes_raise_only_file_format_errors(
        mode: str, edits: list[tuple[float, int]]) -> None:
    """Bytes overwritten anywhere (lengths, opcodes, chunk data, JSON): no exception of
    mcap, struct, zstd, msgspec, Unicode... escapes; only FileFormatError."""
    data = bytearray(VALID[mode])
    for where, value in edits:
        data[int(where * len(data))] = value
    _only_dalog_errors(bytes(data))


@settings(max_examples=150, deadline=None)
@given(st.binary(max_size=300))
def test_magic_then_garbage_raises_only_file_format_errors(tail: bytes) -> None:
    _only_dalog_errors(MAGIC + tail)
    _only_dalog_errors(VALID["durable"][:200] + tail)


# ------------------------------------------------------------------ recover's refusals


def _crashed(tmp_path: Path) -> Path:
    path = tmp_path / "crashed.mcap"
    path.write_bytes(VALID["durable"][:-50])
    return path


def test_recover_never_writes_over_its_input(tmp_path: Path) -> None:
    src = _crashed(tmp_path)
    before = src.read_bytes()
    (tmp_path / "link.mcap").symlink_to(src)
    os.link(src, tmp_path / "hard.mcap")
    for dst in (src, tmp_path / "link.mcap", tmp_path / "hard.mcap",
                tmp_path / "." / "crashed.mcap"):
        for overwrite in (False, True):
            with pytest.raises(OutputExistsError):
                recover(src, dst, overwrite=overwrite)
    assert src.read_bytes() == before


def test_recover_refuses_an_existing_output_unless_overwrite(tmp_path: Path) -> None:
    src = _crashed(tmp_path)
    dst = tmp_path / "out.mcap"
    dst.write_bytes(b"keep")
    with pytest.raises(OutputExistsError, match=r"out\.mcap"):
        recover(src, dst)
    assert dst.read_bytes() == b"keep"
    report = recover(src, dst, overwrite=True)
    assert report.messages == 6 and not report.was_finished
    assert open_recording(dst).finished
    assert sorted(os.listdir(tmp_path)) == ["crashed.mcap", "out.mcap"]


def test_recover_of_a_finished_file_copies_it(tmp_path: Path) -> None:
    src = tmp_path / "ok.mcap"
    src.write_bytes(VALID["durable"])
    report = recover(src, tmp_path / "copy.mcap")
    assert report.was_finished and report.trailing_bytes == 0
    assert _read_all(tmp_path / "copy.mcap") == _read_all(src)


@pytest.mark.parametrize("fail", [OSError, KeyboardInterrupt])
def test_recover_leaves_nothing_when_writing_fails(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fail: type[BaseException]) -> None:
    src = _crashed(tmp_path)
    from dalog.mcap import _writer as writer

    real: Callable[..., object] = writer.RecordingWriter.write

    def failing(self: object, event: ev.Event, t: int) -> None:
        if event.seq == 3:
            raise fail
        real(self, event, t)

    monkeypatch.setattr(writer.RecordingWriter, "write", failing)
    with pytest.raises(fail):
        recover(src, tmp_path / "out.mcap")
    assert sorted(os.listdir(tmp_path)) == ["crashed.mcap"]


def test_schema_bytes_are_not_required_to_match(tmp_path: Path) -> None:
    """Validation is by decoding into the type the schema name names (raw files carry '{}')."""
    path = _raw(tmp_path / "x.mcap", [START, ("/perception", "dalog.Perception",
                                              PERCEPTION % 1)])
    assert _read_all(path) == [START_EVENT, codec.decode(ev.Perception, PERCEPTION % 1)]
