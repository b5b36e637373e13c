"""The study station in a real browser: Debian's Chromium, headless, with fake camera and
microphone, driving a real ``dalog study`` process (tests/study/browser.py)."""

from __future__ import annotations

import signal
import time
from collections import Counter
from pathlib import Path

import pytest

from dalog import events as ev
from dalog.events import side
from dalog.mcap import open_recording
from dalog.replay.files import verify_file

from browser import (
    Study,
    browsers,
    by,
    chromium,
    console_state,
    end_session,
    js,
    needs_browser,
    open_pages,
    turn,
    until,
)

pytestmark = [needs_browser, pytest.mark.timeout(240)]

SENTENCES = [("apple", "ringo da yo", 1), ("banana", "banana desu ka", -1),
             ("apple", "ringo da ne", 1), ("banana", "banana da yo", 1),
             ("apple", "ringo desu ka", -1)]


def decisions(path: Path) -> list[ev.Decision]:
    return [e for e in open_recording(path).events() if isinstance(e, ev.Decision)]


def test_a_ten_turn_session_records_what_the_pages_showed_with_camera_and_sound(
        tmp_path: Path) -> None:
    """End to end: 10 turns by a scripted participant and experimenter, JPEG camera at 5
    frames a second and sound, with the autoplay policy that needs a gesture. The file's
    turns, rewards and decisions are those the pages showed; frames and sound are there,
    as long as the session, with increasing times; the file verifies."""
    out = tmp_path / "S20.mcap"
    study = Study(out, "--video", "jpeg")
    try:
        with browsers(tmp_path, 1, autoplay_gesture=True) as [p], browsers(tmp_path, 1) as [c]:
            open_pages(study, p, c)
            began = time.monotonic()
            shown = [turn(p, c, n, *SENTENCES[(n - 1) % 5]) for n in range(1, 11)]
            until(lambda: js(p, "window.dalogPage.stats.frames") >= 5, what="frames")
            seconds = time.monotonic() - began
            stats = js(p, "window.dalogPage.stats")
            played = js(p, "window.dalogPage.robot.played")
            c.find_element(*by("#note")).send_keys("went well\n")
            until(lambda: console_state(c)["notes"], what="the note")
            end_session(c)
            code, printed, _ = study.wait()
    finally:
        study.close()
    assert code == 0 and "10 turns recorded (completed)" in printed
    recorded = decisions(out)
    assert [(d.turn, d.motion, d.speech) for d in recorded] == [
        (n, s["motion"], s["speech"]) for n, s in enumerate(shown, 1)]
    rewards = [e for e in open_recording(out).events() if isinstance(e, ev.Reward)]
    assert [r.value for r in rewards] == [SENTENCES[(n - 1) % 5][2] for n in range(1, 11)]
    assert played["motions"] == 10
    assert played["clips"] == sum(s["speech"] == "nee" for s in shown)
    assert verify_file(out).ok
    media = list(open_recording(out).side_messages(side.MEDIA_TOPICS))
    frames = [m for m in media if m.topic == "/camera"]
    sound = [m for m in media if m.topic == "/audio"]
    assert {m.schema for m in frames} == {"foxglove.CompressedImage"}
    # (what the page had sent when the turns were over; more came before the end)
    assert len(frames) >= stats["frames"] >= 0.4 * 5 * seconds
    for m in frames[:3]:
        image = m.decode_side()
        assert isinstance(image, side.CompressedImage) and image.data[:3] == b"\xff\xd8\xff"
    samples = sum(len(m.decode_side().data) // 2 for m in sound)  # type: ignore[union-attr]
    assert samples >= stats["audio"]
    assert 0.5 * 16000 * seconds <= samples <= 1.5 * 16000 * (seconds + 5)
    for stream in (frames, sound):
        times = [m.publish_time_ns for m in stream]
        assert times == sorted(times) and len(set(times)) == len(times)
        logs = [m.log_time_ns for m in stream]
        assert logs == sorted(logs)
    status = [m.decode_side() for m in open_recording(out).side_messages(("/media/status",))]
    assert {(s.medium, s.state, s.encoding) for s in status} == {  # type: ignore[union-attr]
        ("camera", "granted", "jpeg"), ("microphone", "granted", "pcm-s16")}


def test_the_camera_codec_is_chosen_by_trying_it_and_recorded(tmp_path: Path) -> None:
    """With --video auto the page tries WebCodecs' H.264 encoder: the camera's media
    status says what it chose, and the frames on /camera have the matching schema."""
    out = tmp_path / "S21.mcap"
    study = Study(out)
    try:
        with browsers(tmp_path, 2) as (p, c):
            open_pages(study, p, c)
            turn(p, c, 1, "apple", "ringo da yo", 1)
            until(lambda: js(p, "window.dalogPage.stats.frames") >= 3, what="frames")
            chosen = js(p, "window.dalogPage.encoding")
    finally:
        study.close()
    schema = {"h264": "foxglove.CompressedVideo", "jpeg": "foxglove.CompressedImage"}[chosen]
    # (stopped by SIGTERM: the session is closed as interrupted, the file finished)
    msgs = list(open_recording(out).side_messages(("/camera", "/media/status")))
    assert {m.schema for m in msgs if m.topic == "/camera"} == {schema}
    camera = [m.decode_side() for m in msgs if m.topic == "/media/status"]
    assert [s.encoding for s in camera if s.medium == "camera"] == [chosen]  # type: ignore[union-attr]


def test_a_refused_camera_is_recorded_and_the_session_goes_on(tmp_path: Path) -> None:
    """The participant refuses the camera: a refusal event, no frame, sound still
    recorded, the turns as usual."""
    out = tmp_path / "S22.mcap"
    study = Study(out)
    try:
        with browsers(tmp_path, 1, camera=False) as [p], browsers(tmp_path, 1) as [c]:
            open_pages(study, p, c)
            for n in (1, 2):
                turn(p, c, n, *SENTENCES[n - 1])
            until(lambda: js(p, "window.dalogPage.stats.audio") > 3200, what="sound")
            end_session(c)
            assert study.wait()[0] == 0
    finally:
        study.close()
    msgs = list(open_recording(out).side_messages())
    status = [m.decode_side() for m in msgs if m.topic == "/media/status"]
    assert ("camera", "refused") in {(s.medium, s.state) for s in status}  # type: ignore[union-attr]
    assert not [m for m in msgs if m.topic == "/camera"]
    assert [m for m in msgs if m.topic == "/audio"]
    assert len(decisions(out)) == 2


def test_a_closed_tab_ends_nothing_and_a_reload_resumes(tmp_path: Path) -> None:
    """The participant's tab closes mid-turn: the console says so and the session waits;
    a new tab carries on. A reload of the console mid-turn resumes it. Nothing is applied
    twice: one perception per turn."""
    out = tmp_path / "S23.mcap"
    study = Study(out)
    try:
        with browsers(tmp_path, 1) as [c]:
            p = chromium(tmp_path)
            open_pages(study, p, c, media=False)
            turn(p, c, 1, "apple", "ringo da yo", 1)
            p.find_element(*by(".object[data-object=banana]")).click()
            until(lambda: console_state(c)["turn"] == 2, what="turn 2 begun")
            p.quit()
            until(lambda: "CLOSED" in c.find_element(*by("#pages")).text,
                  what="the console saying the page closed")
            c.refresh()
            until(lambda: js(c, "window.dalogConsole.state") is not None, what="reload")
            assert console_state(c)["phase"] == "perceived"
            c.find_element(*by("#say")).send_keys("banana da ne\n")
            until(lambda: console_state(c)["phase"] == "decided", what="decision")
            p = chromium(tmp_path)
            try:
                p.get(study.participant_url)
                until(lambda: js(p, "window.dalogPage && window.dalogPage.ready"))
                p.find_element(*by("#start")).click()
                p.find_element(*by("#plus")).click()
                until(lambda: console_state(c)["answered"] == 2, what="turn 2's reward")
                p.refresh()
                until(lambda: js(p, "window.dalogPage && window.dalogPage.ready"))
                p.find_element(*by("#start")).click()
                turn(p, c, 3, "apple", "ringo desu ka", -1)
            finally:
                p.quit()
            end_session(c)
            assert study.wait()[0] == 0
    finally:
        study.close()
    kinds = Counter(type(e).__name__ for e in open_recording(out).events())
    assert kinds["Perception"] == 3 and kinds["Reward"] == 3 and kinds["Utterance"] == 3
    assert verify_file(out).ok


def test_sigkill_mid_session_keeps_every_acknowledged_input(tmp_path: Path) -> None:
    """The server is killed (SIGKILL) mid-turn: the file reads back, with every input
    the pages had acknowledged (their outboxes empty)."""
    out = tmp_path / "S24.mcap"
    study = Study(out)
    try:
        with browsers(tmp_path, 2) as (p, c):
            open_pages(study, p, c)
            for n in (1, 2, 3):
                turn(p, c, n, *SENTENCES[n - 1])
            p.find_element(*by(".object[data-object=banana]")).click()
            c_box = c.find_element(*by("#note"))
            c_box.send_keys("about to crash\n")
            until(lambda: js(p, "window.dalogPage && true") and not js(
                p, "JSON.parse(sessionStorage.getItem('dalog.participant.outbox')).length")
                and not js(c, "JSON.parse(sessionStorage.getItem('dalog.console.outbox'))"
                           ".length"), what="every input acknowledged")
            study.signal(signal.SIGKILL)
            study.proc.wait(timeout=10)
    finally:
        study.close()
    rec = open_recording(out)
    with pytest.warns(UserWarning, match="unfinished"):
        events = list(rec.events())
    kinds = Counter(type(e).__name__ for e in events)
    assert kinds["Reward"] == 3 and kinds["Perception"] == 4
    with pytest.warns(UserWarning, match="unfinished"):
        notes = [m.decode_side() for m in open_recording(out).side_messages(("/note",))]
    assert [n.text for n in notes] == ["about to crash"]  # type: ignore[union-attr]


def test_a_second_console_is_read_only(tmp_path: Path) -> None:
    """The participant page is opened first, then two consoles: the second shows the
    session and a read-only banner, and its keys record nothing."""
    out = tmp_path / "S25.mcap"
    study = Study(out)
    try:
        with browsers(tmp_path, 3) as (p, c, c2):
            p.get(study.participant_url)
            until(lambda: js(p, "window.dalogPage && window.dalogPage.ready"))
            p.find_element(*by("#start")).click()
            c.get(study.console_url)
            until(lambda: js(c, "window.dalogConsole && window.dalogConsole.ready"))
            c2.get(study.console_url)
            until(lambda: js(c2, "window.dalogConsole && window.dalogConsole.ready"))
            until(lambda: js(c2, "window.dalogConsole.readonly"), what="read-only")
            assert c2.find_element(*by("#banner")).is_displayed()
            assert not c2.find_element(*by("#plus")).is_enabled()
            turn(p, c, 1, "apple", "ringo da yo", 1)
            until(lambda: js(c2, "window.dalogConsole.state.answered") == 1,
                  what="the second console following")
            c2.find_element(*by("body")).send_keys("u")  # undo, from a read-only console
            c2.find_element(*by("body")).send_keys("1")
            time.sleep(0.5)
            assert console_state(c)["turn"] == 1 and console_state(c)["answered"] == 1
            end_session(c)
            assert study.wait()[0] == 0
    finally:
        study.close()
    kinds = Counter(type(e).__name__ for e in open_recording(out).events())
    assert kinds["Perception"] == 1 and kinds["Undo"] == 0


def test_abort_with_a_reason_and_sigterm_close_the_session(tmp_path: Path) -> None:
    """Abort from the console asks for a reason, records it and ends the session as
    operator_quit; SIGTERM ends another as interrupted (exit status 143)."""
    out = tmp_path / "S26.mcap"
    study = Study(out)
    try:
        with browsers(tmp_path, 2) as (p, c):
            open_pages(study, p, c, media=False)
            turn(p, c, 1, "apple", "ringo da yo", 1)
            c.execute_script("window.prompt = () => 'the participant had to leave';")
            c.find_element(*by("#abort")).click()
            code, printed, _ = study.wait()
    finally:
        study.close()
    assert code == 0 and "(operator_quit)" in printed
    notes = [m.decode_side() for m in open_recording(out).side_messages(("/note",))]
    assert [(n.kind, n.text) for n in notes] == [  # type: ignore[union-attr]
        ("abort", "the participant had to leave")]
    other = tmp_path / "S27.mcap"
    study = Study(other)
    try:
        study.signal(signal.SIGTERM)
        code, printed, _ = study.wait()
    finally:
        study.close()
    assert code == 143
    end = [e for e in open_recording(other).events() if isinstance(e, ev.SessionEnd)]
    assert end[0].reason == "interrupted"


def test_a_recorded_session_plays_back_in_both_pages(tmp_path: Path) -> None:
    """dalog study --replay: the robot answers each recorded decision, the console's plots
    reach the last turn, the camera's frames reach the console; nothing is written and
    every page is read-only."""
    import io
    import subprocess
    import sys

    from PIL import Image

    from dalog.record.session import Session

    src = tmp_path / "R1.mcap"
    now = [1_700_000_000 * 10**9]
    buf = io.BytesIO()
    Image.new("RGB", (64, 48), (200, 30, 30)).save(buf, "JPEG")
    with Session(src, participant="R1", seed=4, clock=lambda: now[0]) as s:
        for obj, text, value in SENTENCES:
            now[0] += 300_000_000
            s.perceive(obj)
            s.frame(buf.getvalue())
            s.hear(text)
            now[0] += 300_000_000
            s.reward(value)
        s.note("end of the recording")
    before = sorted(p.name for p in tmp_path.iterdir())
    proc = subprocess.Popen([sys.executable, "-m", "dalog", "study", "--replay", str(src),
                             "--port", "0", "--speed", "4"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        urls = []
        while len(urls) < 2:
            line = proc.stdout.readline()
            assert line, proc.stderr.read() if proc.stderr else ""
            urls += [w for w in line.split() if w.startswith("http")]
        with browsers(tmp_path, 2) as (p, c):
            p.get(urls[0])
            until(lambda: js(p, "window.dalogPage && window.dalogPage.ready"), what="page")
            c.get(urls[1])
            until(lambda: js(c, "window.dalogConsole && window.dalogConsole.ready"))
            until(lambda: console_state(c)["replay_done"], timeout=30, what="the end")
            state = console_state(c)
            assert state["answered"] == len(SENTENCES) and len(state["rows"]) == 5
            assert [n["text"] for n in state["notes"]] == ["end of the recording"]
            assert js(c, "window.dalogConsole.player.frames") >= 1
            assert js(c, "window.dalogConsole.readonly") is True
            assert js(p, "window.dalogPage.robot.played.motions") >= 3
            assert not c.find_element(*by("#plus")).is_enabled()
    finally:
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
    assert "replay stopped" in out and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith("profile")) \
        == [n for n in before if not n.startswith("profile")]


def test_bad_input_gets_one_line_on_the_console_and_the_session_goes_on(
        tmp_path: Path) -> None:
    """From the participant page: a frame over the bound, a frame that is not JPEG, an
    unknown sample rate, a message of another session and a replayed sequence number.
    Each is one line on the console; nothing is recorded for them, nothing twice, and the
    next turn is recorded."""
    out = tmp_path / "S28.mcap"
    study = Study(out)
    try:
        with browsers(tmp_path, 2) as (p, c):
            open_pages(study, p, c, media=False)
            until(lambda: js(p, "window.dalogLink.clockReady"), what="the page's clock")
            turn(p, c, 1, "apple", "ringo da yo", 1)
            p.execute_script("""
                const link = window.dalogLink, t = Station.nowNs();
                const big = new Uint8Array((1 << 20) + 10); big.set([0xff, 0xd8, 0xff]);
                link.media("frame", {t, fmt: "jpeg"}, big.buffer);
                const png = new Uint8Array([0x89, 0x50, 0x4e, 0x47]);
                link.media("frame", {t, fmt: "jpeg"}, png.buffer);
                const odd = {t, fmt: "pcm-s16", rate: 12345, channels: 1};
                link.media("audio", odd, new Uint8Array(64).buffer);
                const old = {sid: "an-old-session", client: link.client, seq: link.seq + 1,
                             type: "perception", object: "apple"};
                link.ws.send(JSON.stringify(old));
                const replayed = {sid: link.sid, client: link.client, seq: 1, type: "media",
                                  medium: "camera", state: "granted"};
                link.ws.send(JSON.stringify(replayed));
            """)
            until(lambda: len(c.find_element(*by("#log")).text.splitlines()) >= 5,
                  what="the errors on the console")
            log = c.find_element(*by("#log")).text
            for why in ("limit", "not JPEG", "unknown sample rate 12345", "an-old-session",
                        "#1: a repeat"):
                assert why in log, (why, log)
            assert all(len(line) < 300 for line in log.splitlines())
            turn(p, c, 2, "banana", "banana desu ka", -1)
            end_session(c)
            assert study.wait()[0] == 0
    finally:
        study.close()
    rec = open_recording(out)
    kinds = Counter(type(e).__name__ for e in rec.events())
    assert kinds["Perception"] == 2 and kinds["Reward"] == 2
    side_msgs = list(open_recording(out).side_messages())
    assert not [m for m in side_msgs if m.topic in ("/camera", "/audio")]
    # the replayed message (seq 1, the page's first: its clock) was dropped, not applied
    assert [m.topic for m in side_msgs].count("/media/clock") == 1
    assert not [m for m in side_msgs if m.topic == "/media/status"]
    start = next(iter(open_recording(out).events()))
    assert isinstance(start, ev.SessionStart)
    assert start.metadata["station"] == "browser"
    assert len(start.metadata["robot_behaviours"]) >= 16
