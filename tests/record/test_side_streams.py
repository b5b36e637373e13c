"""Side streams (notes, media status, clock, speech spans, camera frames, sound): recorded
beside the events the moment they happen, never part of the event stream, bounded, and
readable by every reader of the file."""

from __future__ import annotations

import base64
import io
import json
import subprocess
import sys
from pathlib import Path

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dalog import events as ev
from dalog.errors import DalogError, FileFormatError
from dalog.events import side
from dalog.mcap import RecordingWriter, open_recording
from dalog.record.drivers import jsonl
from dalog.record.media import (
    AUDIO_SPEEDUP,
    MAX_FRAME_BYTES,
    MAX_FRAMES_PER_S,
    MediaError,
    MediaGate,
)
from dalog.record.session import Session
from dalog.replay.files import replay_file, verify_file

JPEG = b"\xff\xd8\xff\xe0" + bytes(range(256)) * 4
T0 = 1_700_000_000 * 10**9


class Clock:
    def __init__(self) -> None:
        self.t = T0

    def __call__(self) -> int:
        self.t += 1_000_000
        return self.t


def session_with_media(path: Path, media: bool) -> None:
    """Three turns; with ``media``, every side stream between the inputs."""
    with Session(path, participant="S1", seed=5, clock=Clock()) as s:
        if media:
            s.media_status("camera", "granted", device="cam", encoding="jpeg")
            s.clock_sync("page", 1200, 40, 8)
        for _ in range(3):
            s.perceive("apple")
            if media:
                s.frame(JPEG)
                s.audio(b"\x01\x00" * 1600, sample_rate=16000)
            s.hear("ringo da yo")
            if media:
                s.speech_span(T0, T0 + 10**9)
                s.note("smiles")
            s.reward(1)


def test_side_streams_leave_the_event_stream_as_it_is(tmp_path: Path) -> None:
    """The same session with and without side streams has the same events (seq,
    decisions and all; only the reward latencies, clock readings, differ): no reducer
    ever sees a side message."""
    a, b = tmp_path / "plain.mcap", tmp_path / "media.mcap"
    session_with_media(a, media=False)
    session_with_media(b, media=True)
    def kept(path: Path) -> list[ev.Event]:  # (a reward's latency is a clock's reading)
        return [msgspec.structs.replace(e, latency_s=None) if isinstance(e, ev.Reward)
                else e for e in open_recording(path).events()]

    assert kept(a) == kept(b)
    assert verify_file(b).ok
    kinds = [m.topic for m in open_recording(b).side_messages()]
    assert kinds.count("/camera") == 3 and kinds.count("/audio") == 3
    assert kinds.count("/note") == 3 and kinds[:2] == ["/media/status", "/media/clock"]


def test_indexed_and_streaming_mcap_readers_see_every_side_message(tmp_path: Path) -> None:
    """mcap's indexed reader (which sees only messages in indexed chunks) and its
    stream reader both find the media, with Foxglove's schemas and publish times."""
    from mcap.reader import make_reader
    from mcap.stream_reader import StreamReader

    path = tmp_path / "media.mcap"
    session_with_media(path, media=True)
    with path.open("rb") as f:
        indexed = [(c.topic, s.name) for s, c, _ in make_reader(f).iter_messages(
            log_time_order=False)]
    assert indexed.count(("/camera", "foxglove.CompressedImage")) == 3
    assert indexed.count(("/audio", "foxglove.RawAudio")) == 3
    with path.open("rb") as f:
        records = list(StreamReader(f).records)
    schemas = {r.name: r for r in records if type(r).__name__ == "Schema"}
    image_schema = json.loads(schemas["foxglove.CompressedImage"].data)
    assert image_schema["title"] == "foxglove.CompressedImage"
    frame = json.loads(next(m.data for s, c, m in make_reader(path.open("rb"))
                            .iter_messages(topics=["/camera"])))
    assert base64.b64decode(frame["data"]) == JPEG and frame["format"] == "jpeg"


def test_replay_copies_the_side_streams_through(tmp_path: Path) -> None:
    """replay re-derives the events and copies every side message unchanged (bytes, log
    and publish times); the copy verifies."""
    src, dst = tmp_path / "media.mcap", tmp_path / "replayed.mcap"
    session_with_media(src, media=True)
    replay_file(src, dst, overrides={"alpha": "0.3"})
    assert list(open_recording(src).side_messages()) == list(
        open_recording(dst).side_messages())
    assert verify_file(dst).ok


def test_a_side_schema_on_another_topic_is_refused(tmp_path: Path) -> None:
    """A dalog.Note on /camera is not a side stream dalog knows: one line naming it."""
    from dalog.mcap import _records as r  # noqa: F401  (the writer's own records)

    path = tmp_path / "bad.mcap"
    with RecordingWriter(path, mode="bulk") as w:
        w.write(ev.SessionStart(seq=0, turn=0, learner="stepwise", params={}, seed=1,
                                rng="dalog.rng.v2", world=_world(), participant="S",
                                dalog_version="x"), T0)
        w._sink.register_schema("dalog.Note", "jsonschema", side.schema_bytes("dalog.Note"))
        w._sink.register_channel("/camera", "json", len(w._sink._schemas))
    with pytest.raises(FileFormatError, match="belongs on topic /note"):
        list(open_recording(path).events())


def _world() -> ev.World:
    from dalog.world import load_world

    return load_world(None)


def test_the_writer_refuses_what_is_not_a_side_stream(tmp_path: Path) -> None:
    with RecordingWriter(tmp_path / "x.mcap", mode="bulk") as w, pytest.raises(
            DalogError, match="not a side stream"):
        w.write_side_raw("foxglove.PointCloud", b"{}", T0)


@pytest.mark.parametrize(("fmt", "data", "why"), [
    ("jpeg", b"", "empty frame"),
    ("jpeg", b"GIF89a" + b"\x00" * 10, "not JPEG"),
    ("jpeg", b"\xff\xd8\xff" + b"\x00" * MAX_FRAME_BYTES, "limit"),
    ("png", JPEG, "unknown frame format 'png'"),
])
def test_the_gate_refuses_bad_frames(fmt: str, data: bytes, why: str) -> None:
    with pytest.raises(MediaError, match=why):
        MediaGate().frame(data, fmt, T0)


@pytest.mark.parametrize(("fmt", "rate", "channels", "data", "why"), [
    ("pcm-f32", 16000, 1, b"\x00\x00", "unknown format"),
    ("pcm-s16", 44000, 1, b"\x00\x00", "unknown sample rate 44000"),
    ("pcm-s16", 16000, 3, b"\x00" * 6, "3 channels"),
    ("pcm-s16", 16000, 2, b"\x00" * 6, "4-byte sample frames"),
    ("pcm-s16", 8000, 1, b"\x00" * 16002, "limit 1 s"),
])
def test_the_gate_refuses_bad_sound(fmt: str, rate: int, channels: int, data: bytes,
                                    why: str) -> None:
    with pytest.raises(MediaError, match=why):
        MediaGate().audio(data, fmt, rate, channels, T0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 200_000_000), min_size=1, max_size=120))
def test_the_gate_never_takes_more_frames_than_the_bound(gaps: list[int]) -> None:
    """Whatever the arrival times, the frames taken by time t are at most the burst plus
    the rate times the time elapsed."""
    gate = MediaGate()
    t, taken = T0, 0
    for gap in gaps:
        t += gap
        try:
            gate.frame(JPEG, "jpeg", t)
            taken += 1
        except MediaError:
            pass
        assert taken <= MAX_FRAMES_PER_S + MAX_FRAMES_PER_S * (t - T0) / 1e9 + 1e-9


def test_the_gate_takes_sound_up_to_its_speedup() -> None:
    """Blocks of 0.1 s arriving all at once: the burst is AUDIO_SPEEDUP seconds."""
    gate, taken = MediaGate(), 0
    with pytest.raises(MediaError, match="real time"):
        for _ in range(1000):
            gate.audio(b"\x00\x00" * 1600, "pcm-s16", 16000, 1, T0)
            taken += 1
    assert taken == AUDIO_SPEEDUP * 10


def test_the_line_protocol_takes_side_streams(tmp_path: Path) -> None:
    """A robot sends a note, its camera's state, a frame, sound and a span as lines; a
    bad frame gets an error line and the session goes on."""
    path = tmp_path / "robot.mcap"
    b64 = base64.b64encode(JPEG).decode()
    lines = [
        {"type": "media", "medium": "camera", "state": "granted", "device": "head"},
        {"type": "perception", "object": "apple"},
        {"type": "frame", "data": b64, "time_ns": T0},
        {"type": "frame", "data": "not base64!"},
        {"type": "frame", "data": base64.b64encode(b"GIF89a").decode()},
        {"type": "audio", "data": base64.b64encode(b"\x00\x00" * 160).decode(),
         "sample_rate": 16000},
        {"type": "utterance", "text": "ringo da yo"},
        {"type": "span", "start_ns": T0, "end_ns": T0 + 5},
        {"type": "note", "text": "ok"},
        {"type": "reward", "value": 1},
    ]
    out = io.StringIO()
    with Session(path, participant="R") as s:
        jsonl.run(s, [json.dumps(x) for x in lines], out)
    replies = [json.loads(x) for x in out.getvalue().splitlines()]
    errors = [(r["line"], r["message"]) for r in replies if r["type"] == "error"]
    assert [n for n, _ in errors] == [4, 5]
    assert "not base64" in errors[0][1] and "not JPEG" in errors[1][1]
    got = [m.topic for m in open_recording(path).side_messages()]
    assert got == ["/media/status", "/camera", "/audio", "/utterance/span", "/note"]
    frame = next(m for m in open_recording(path).side_messages(("/camera",)))
    assert frame.publish_time_ns == T0


def test_side_messages_are_checked_against_their_schema(tmp_path: Path) -> None:
    """A note longer than a text's limit is refused before anything is written."""
    with Session(tmp_path / "s.mcap", participant="S") as s:
        with pytest.raises(DalogError, match="/note"):
            s.note("x" * (ev.LIMITS["text"] + 1))
        with pytest.raises(DalogError, match="speech span"):
            s.speech_span(10, 5)
    assert list(open_recording(tmp_path / "s.mcap").side_messages()) == []


def test_a_killed_session_keeps_every_side_message_written(tmp_path: Path) -> None:
    """SIGKILL after a frame and a note: both are in the file, which reads as an
    unfinished recording (each side message is a durable group of its own)."""
    path = tmp_path / "killed.mcap"
    code = f"""
import os, signal
from dalog.record.session import Session
s = Session({str(path)!r}, participant="K")
s.perceive("apple")
s.frame({JPEG!r})
s.note("before the kill")
os.kill(os.getpid(), signal.SIGKILL)
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=60)
    assert proc.returncode == -9
    rec = open_recording(path)
    with pytest.warns(UserWarning):
        topics = [m.topic for m in rec.side_messages()]
    assert topics == ["/camera", "/note"]


def test_a_side_message_decodes_only_if_it_fits_its_schema() -> None:
    from dalog.mcap import RawMessage

    raw = RawMessage("/note", T0, b'{"turn": 1, "text": 5}', "dalog.Note", T0)
    with pytest.raises(FileFormatError, match=r"fails schema dalog\.Note"):
        raw.decode_side()
    good = RawMessage("/note", T0, msgspec.json.encode(side.Note(turn=1, text="a")),
                      "dalog.Note", T0)
    assert good.decode_side() == side.Note(turn=1, text="a")
