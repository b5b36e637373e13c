"""dalog view of a session with camera and sound: the frame at each turn, the sound's
level and the utterances' spans, and a camera view in the blueprint (read back from the
.rrd with rerun's own reader)."""

from __future__ import annotations

import io
from collections import defaultdict
from pathlib import Path

from rerun.chunk import RrdReader

from dalog.record.session import Session
from dalog.view.files import read_session, save

T0 = 1_700_000_000 * 10**9


def jpeg(level: int) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGB", (32, 24), (level, 0, 0)).save(buf, "JPEG")
    return buf.getvalue()


def media_session(path: Path, turns: int = 4) -> None:
    now = [T0]

    def clock() -> int:
        return now[0]

    with Session(path, participant="S40", seed=2, clock=clock) as s:
        for t in range(1, turns + 1):
            s.perceive("apple")
            for k in range(3):
                now[0] += 200_000_000
                s.frame(jpeg(40 * t + k), capture_ns=now[0] - 10_000_000)
                s.audio(b"\x00\x10" * 1600, sample_rate=16000, capture_ns=now[0] - 10**8)
            s.hear("ringo da yo")
            s.speech_span(now[0] - 400_000_000, now[0] - 100_000_000)
            s.reward(1)


def test_the_view_shows_the_camera_at_each_turn_and_marks_the_spans(tmp_path: Path) -> None:
    src, out = tmp_path / "S40.mcap", tmp_path / "S40.rrd"
    media_session(src)
    save([read_session(src)], out)
    images: dict[int, int] = defaultdict(int)
    level, speech = [], []
    for chunk in RrdReader(out).stream():
        rb = chunk.to_record_batch()
        names = rb.schema.names
        if chunk.entity_path == "/camera" and "EncodedImage:blob" in names:
            for turn in rb.column("turn").to_pylist():
                images[turn] += 1
        elif chunk.entity_path == "/audio/level" and "Scalars:scalars" in names:
            level += [v[0] for v in rb.column("Scalars:scalars").to_pylist()]
        elif chunk.entity_path == "/audio/speech" and "Scalars:scalars" in names:
            speech += [v[0] for v in rb.column("Scalars:scalars").to_pylist()]
    assert dict(images) == {1: 3, 2: 3, 3: 3, 4: 3}
    assert len(level) == 12 and all(abs(v - 4096 / 32768) < 1e-9 for v in level)
    assert speech == [0.0, 1.0, 1.0, 0.0] * 4
    reader = RrdReader(out)
    (bp,) = reader.blueprints()
    names = set()
    for chunk in reader.stream(store=bp):
        rb = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in rb.schema.names:
            names.update(v[0] for v in rb.column("ViewBlueprint:display_name").to_pylist())
    assert "camera" in names
    assert any(n.startswith("sound:") for n in names)


def test_a_session_without_media_has_no_camera_view(tmp_path: Path) -> None:
    rec = Path(__file__).parents[2] / "recordings" / "tightening-stepwise.mcap"
    out = tmp_path / "plain.rrd"
    save([read_session(rec)], out)
    reader = RrdReader(out)
    assert not any(c.entity_path.startswith(("/camera", "/audio")) for c in reader.stream())
    (bp,) = reader.blueprints()
    names = set()
    for chunk in reader.stream(store=bp):
        rb = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in rb.schema.names:
            names.update(v[0] for v in rb.column("ViewBlueprint:display_name").to_pylist())
    assert "camera" not in names
