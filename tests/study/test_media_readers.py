"""A 100-turn session with camera at 5 frames a second and sound, as other readers see it:
mcap's indexed reader, @mcap/core's indexed reader (Node, as Foxglove), and ajv checking
every message against its channel's schema, Foxglove's own for the media."""

from __future__ import annotations

import io
import json
import subprocess
from pathlib import Path

import pytest

from dalog.events import side
from dalog.mcap import open_recording
from dalog.record.drivers.study import STUDY_STREAMS
from dalog.record.session import Session

from node_packages import NODE, NODE_DIR, installed, needs_node

FPS, RATE, TURNS = 5, 16000, 100
FOXGLOVE = Path(__file__).parents[2] / "dalog" / "data" / "foxglove"


def jpeg(n: int) -> bytes:
    """A small real JPEG (a grey level per frame)."""
    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGB", (64, 48), (n % 256, 80, 160)).save(buf, "JPEG")
    return buf.getvalue()


@pytest.fixture(scope="module")
def session_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """100 turns of 2 s each: 10 frames and 20 blocks of 0.1 s of sound a turn."""
    path = tmp_path_factory.mktemp("media") / "S30.mcap"
    now = [1_700_000_000 * 10**9]

    def clock() -> int:
        return now[0]

    frames = [jpeg(n) for n in range(8)]
    with Session(path, participant="S30", seed=1, clock=clock,
                 side_streams=STUDY_STREAMS) as s:
        s.media_status("camera", "granted", device="fake", encoding="jpeg")
        s.media_status("microphone", "granted", device="fake", encoding="pcm-s16")
        for t in range(TURNS):
            s.perceive("apple" if t % 2 else "banana")
            for k in range(20):
                now[0] += 100_000_000
                s.audio(b"\x10\x00" * (RATE // 10), sample_rate=RATE,
                        capture_ns=now[0] - 100_000_000)
                if k % 2 == 0:
                    s.frame(frames[(t + k) % 8], capture_ns=now[0] - 30_000_000)
                if k == 5:
                    s.hear("ringo da yo" if t % 2 else "banana desu ka")
            s.speech_span(now[0] - 1_500_000_000, now[0] - 500_000_000)
            s.reward(1)
    return path


def test_mcap_s_indexed_reader_sees_every_frame_and_block(session_file: Path) -> None:
    from mcap.reader import make_reader

    with session_file.open("rb") as f:
        topics = [c.topic for _, c, _ in make_reader(f).iter_messages(log_time_order=False)]
    assert topics.count("/camera") == TURNS * 2 * FPS
    assert topics.count("/audio") == TURNS * 20
    assert topics.count("/utterance/span") == TURNS


@needs_node
def test_mcap_core_and_ajv_read_it_as_foxglove_does(session_file: Path) -> None:
    """@mcap/core's indexed reader counts what mcap's does; every message, the media
    included, validates against the schema of its channel (ajv, draft 2020-12)."""
    from mcap.reader import make_reader

    installed()
    assert NODE is not None
    proc = subprocess.run([NODE, str(NODE_DIR / "count_messages.js"), str(session_file)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    with session_file.open("rb") as f:
        expected = sum(1 for _ in make_reader(f).iter_messages())
    assert json.loads(proc.stdout) == {str(session_file): expected}
    proc = subprocess.run([NODE, str(NODE_DIR / "validate.mjs"), str(session_file)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    result = json.loads(proc.stdout)
    assert result["invalid"] == 0 and result["messages"] == expected
    assert result["topics"]["/camera"] == TURNS * 2 * FPS


@needs_node
def test_the_bundled_media_schemas_are_foxglove_s_own() -> None:
    """dalog/data/foxglove holds @foxglove/schemas' JSON Schemas unchanged (the lock's
    version): what a file says its media are is what Foxglove reads them as."""
    installed()
    assert NODE is not None
    names = sorted(p.stem for p in FOXGLOVE.glob("*.json"))
    assert names == ["CompressedImage", "CompressedVideo", "RawAudio"]
    proc = subprocess.run([NODE, str(NODE_DIR / "foxglove_schemas.mjs"), *names],
                          capture_output=True, text=True, timeout=120, cwd=NODE_DIR)
    assert proc.returncode == 0, proc.stderr
    theirs = json.loads(proc.stdout)
    for name in names:
        assert json.loads((FOXGLOVE / f"{name}.json").read_text()) == theirs[name], name
        assert side.schema_bytes(f"foxglove.{name}") == (FOXGLOVE / f"{name}.json").read_bytes()


def test_the_spans_find_each_turn_s_sound(session_file: Path) -> None:
    """From a turn, its span; from the span, the blocks of sound inside it (by capture
    time): one second of sound per turn here."""
    rec = open_recording(session_file)
    spans = {}
    blocks: list[tuple[int, int]] = []
    for m in rec.side_messages(("/utterance/span", "/audio")):
        msg = m.decode_side()
        if isinstance(msg, side.SpeechSpan):
            spans[msg.turn] = (msg.start.ns, msg.end.ns)
        else:
            assert isinstance(msg, side.RawAudio)
            blocks.append((m.publish_time_ns, len(msg.data) // 2))
    assert sorted(spans) == list(range(1, TURNS + 1))
    start, end = spans[37]
    inside = sum(n for t, n in blocks if start <= t < end)
    assert inside == RATE


def test_export_lists_media_as_times_and_sizes(session_file: Path, tmp_path: Path) -> None:
    """dalog export writes a media table: a row per side message with its times and
    sizes, never the bytes; a recording without side streams adds no row."""
    import polars as pl

    from dalog.tables.dataset import export_folder

    plain = Path(__file__).parents[2] / "recordings" / "tightening-stepwise.mcap"
    export_folder([session_file, plain], tmp_path / "out", "parquet")
    media = pl.read_parquet(tmp_path / "out" / "media.parquet")
    assert set(media["file"]) == {"S30.mcap"}
    frames = media.filter(pl.col("topic") == "/camera")
    assert frames.height == TURNS * 2 * FPS and frames["bytes"].min() > 100
    sound = media.filter(pl.col("topic") == "/audio")
    assert sound["samples"].sum() == TURNS * 2 * RATE
    assert (sound["capture_time"] < sound["log_time"]).all()
    assert media.filter(pl.col("topic") == "/utterance/span")["turn"].to_list() == list(
        range(1, TURNS + 1))
    assert "data" not in media.columns and media["bytes"].sum() < 10**7
