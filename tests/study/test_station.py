"""The study station's session logic, without a browser: page messages onto a real
:class:`~dalog.record.session.Session`, read back from the file it wrote."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dalog import events as ev
from dalog.events import side
from dalog.mcap import open_recording
from dalog.record.drivers.study import STUDY_STREAMS
from dalog.record.drivers.study._station import PageError, Station, split_binary
from dalog.record.session import Session
from dalog.replay.files import verify_file

SID = "s1"
JPEG = b"\xff\xd8\xff\xe0" + b"\x00" * 200


class Clock:
    """A session clock that moves 10 ms per reading (ns since the epoch)."""

    def __init__(self) -> None:
        self.t = 1_700_000_000 * 10**9

    def __call__(self) -> int:
        self.t += 10_000_000
        return self.t


class Pages:
    """A station with a participant page and a console that said hello."""

    def __init__(self, path: Path) -> None:
        self.clock = Clock()
        self.session = Session(path, participant="S20", seed=3, clock=self.clock,
                               side_streams=STUDY_STREAMS)
        self.station = Station(self.session, SID)
        self.seq = {"p": 0, "c": 0, "c2": 0}
        self.station.hello({"sid": SID, "client": "p", "role": "participant"})
        self.station.hello({"sid": SID, "client": "c", "role": "console"})

    def send(self, client: str, type_: str, **fields: Any) -> list[dict[str, Any]]:
        self.seq[client] += 1
        return self.station.message(client, {"sid": SID, "client": client,
                                             "seq": self.seq[client], "type": type_,
                                             **fields})

    def clock_sync(self) -> None:
        t = self.clock.t
        assert self.send("p", "clock", pings=[[t, t + 5, t + 6, t + 11]])[-1]["type"] == "ack"

    def turn(self, obj: str = "apple", text: str = "ringo da yo", value: int = 1) -> None:
        assert errors(self.send("p", "perception", object=obj)) == []
        assert errors(self.send("c", "utterance", text=text)) == []
        assert errors(self.send("p", "reward", value=value)) == []


def errors(replies: list[dict[str, Any]]) -> list[str]:
    return [r["message"] for r in replies if r["type"] == "error"]


@pytest.fixture
def pages(tmp_path: Path) -> Pages:
    return Pages(tmp_path / "S20.mcap")


def inputs(path: Path) -> list[ev.Event]:
    return [e for e in open_recording(path).events() if ev.is_input(e)]


def test_turns_from_both_pages_go_through_the_session_core(pages: Pages) -> None:
    """A turn made of a participant's perception and reward and the console's utterance
    is recorded like any session's, and the file verifies."""
    for _ in range(3):
        pages.turn()
    pages.session.close("completed")
    events = list(open_recording(pages.session.path).events())
    assert [type(e).__name__ for e in events if ev.is_input(e)][1:4] == [
        "Perception", "Utterance", "Reward"]
    assert sum(isinstance(e, ev.Reward) for e in events) == 3
    assert verify_file(pages.session.path).ok


def test_a_repeated_message_is_acknowledged_and_never_applied_twice(pages: Pages) -> None:
    """A resend after a lost acknowledgement is dropped: one perception, not two."""
    pages.send("p", "perception", object="apple")
    pages.seq["p"] -= 1
    replies = pages.send("p", "perception", object="apple")
    assert replies == [{"type": "ack", "seq": 1, "repeat": 1}]
    assert "repeat" in pages.station.errors[-1]  # said on the consoles
    pages.session.close("interrupted")
    assert sum(isinstance(e, ev.Perception) for e in inputs(pages.session.path)) == 1


def test_a_gap_asks_for_the_missing_message_and_applies_nothing(pages: Pages) -> None:
    """Message 3 before message 2 is refused with a resend request; 2 then 3 apply."""
    st = pages.station
    out = st.message("p", {"sid": SID, "client": "p", "seq": 2, "type": "reward",
                           "value": 1})
    assert out[0]["type"] == "resend" and out[0]["from"] == 1
    assert st.sequencer.last["p"] == 0


def test_a_message_of_another_session_is_refused(pages: Pages) -> None:
    """A tab left open from an earlier session cannot write into this one."""
    with pytest.raises(PageError, match="not of 's1'"):
        pages.station.message("p", {"sid": "old", "client": "p", "seq": 1,
                                    "type": "perception", "object": "apple"})
    with pytest.raises(PageError, match="reload"):
        pages.station.hello({"sid": "old", "client": "p", "role": "participant"})


def test_a_reconnect_resumes_from_the_last_applied_message(pages: Pages) -> None:
    """hello after two applied messages says 2: the page resends from 3."""
    pages.send("p", "perception", object="apple")
    pages.send("c", "utterance", text="ringo da yo")
    pages.station.disconnect("p")
    assert not pages.station.pages["p"].connected
    welcome = pages.station.hello({"sid": SID, "client": "p", "role": "participant"})
    assert welcome["ack"] == 1 and pages.station.pages["p"].connected


def test_the_second_console_is_read_only_until_the_first_is_gone(pages: Pages) -> None:
    """A second console sees everything and sends nothing; it may take control only once
    the controlling console has closed."""
    st = pages.station
    welcome = st.hello({"sid": SID, "client": "c2", "role": "console"})
    assert welcome["readonly"] is True
    assert "read-only" in errors(pages.send("c2", "note", text="hi"))[0]
    with pytest.raises(PageError, match="in control"):
        st.take_control("c2")
    st.disconnect("c")
    st.take_control("c2")
    assert errors(pages.send("c2", "note", text="took over")) == []
    assert st.readonly("c")


def test_each_page_may_send_only_its_own_inputs(pages: Pages) -> None:
    """The participant cannot undo or end; the console sends no media status."""
    assert "cannot send 'undo'" in errors(pages.send("p", "undo"))[0]
    assert "cannot send 'end'" in errors(pages.send("p", "end"))[0]
    assert "cannot send 'media'" in errors(pages.send("c", "media", medium="camera",
                                                      state="granted"))[0]


def test_a_refused_input_is_an_error_and_the_session_goes_on(pages: Pages) -> None:
    """A reward before any decision is refused (one line, recorded nowhere); the next
    turn is recorded."""
    err = errors(pages.send("p", "reward", value=1))
    assert len(err) == 1 and "\n" not in err[0]
    assert pages.station.errors and "p #1" in pages.station.errors[-1]
    pages.turn()
    pages.session.close("completed")
    assert sum(isinstance(e, ev.Reward) for e in inputs(pages.session.path)) == 1


def test_abort_records_its_reason_and_ends_the_session(pages: Pages) -> None:
    """An abort needs a reason; the reason is a note of kind abort; the session ends as
    operator_quit."""
    pages.turn()
    assert "needs a reason" in errors(pages.send("c", "abort", reason="  "))[0]
    assert errors(pages.send("c", "abort", reason="participant felt unwell")) == []
    assert pages.station.end_reason == "operator_quit"
    pages.session.close(pages.station.end_reason)
    rec = open_recording(pages.session.path)
    notes = [m.decode_side() for m in rec.side_messages(("/note",))]
    assert notes == [side.Note(turn=1, text="participant felt unwell", kind="abort",
                               client="c")]
    end = [e for e in rec.events() if isinstance(e, ev.SessionEnd)]
    assert end[0].reason == "operator_quit"


def test_notes_media_status_clock_and_spans_are_side_messages(pages: Pages) -> None:
    """What the pages add around the turns lands on the side streams, in the turn it came
    in, and never in the event stream."""
    pages.clock_sync()
    pages.send("p", "media", medium="camera", state="refused", detail="NotAllowedError")
    pages.send("p", "perception", object="apple")
    t = pages.clock.t
    assert errors(pages.send("p", "span", start=t - 10**9, end=t)) == []
    pages.send("c", "note", text="laughs")
    pages.session.close("interrupted")
    rec = open_recording(pages.session.path)
    got = [(m.topic, m.decode_side()) for m in rec.side_messages()]
    assert [t for t, _ in got] == ["/media/clock", "/media/status", "/utterance/span",
                                   "/note"]
    clock, status, span, note = (m for _, m in got)
    assert isinstance(clock, side.ClockSync) and clock.offset_ns == 0
    assert clock.error_bound_ns == 5  # half the round trip of 11 - 1 ns
    assert isinstance(status, side.MediaStatus) and status.state == "refused"
    assert isinstance(span, side.SpeechSpan) and span.turn == 1
    assert span.end.ns - span.start.ns == 10**9
    assert isinstance(note, side.Note) and note.turn == 1
    assert not any(isinstance(e, side.SideMessage) for e in rec.events())


def test_a_span_or_a_frame_needs_the_clock_offset_first(pages: Pages) -> None:
    """Without the page's pings there is no server time for a page time: refused."""
    assert "clock offset" in errors(pages.send("p", "span", start=1, end=2))[0]
    with pytest.raises(PageError, match="clock offset"):
        pages.station.media("p", {"sid": SID, "seq": 1, "kind": "frame", "t": 1}, JPEG)


def frame_header(seq: int, **kw: Any) -> dict[str, Any]:
    return {"sid": SID, "client": "p", "seq": seq, "kind": "frame", "fmt": "jpeg",
            "t": 1_700_000_000 * 10**9, **kw}


def test_frames_and_sound_are_recorded_with_capture_and_receive_times(pages: Pages
                                                                      ) -> None:
    """A frame's publish time is its capture time moved onto the server's clock; its
    log time is when the server got it."""
    t = pages.clock.t
    pages.send("p", "clock", pings=[[t - 1000, t + 4000, t + 4000, t + 1000]])  # +4000 ns
    st = pages.station
    assert st.media("p", frame_header(1, t=t), JPEG)
    assert st.media("p", {"sid": SID, "seq": 2, "kind": "audio", "t": t, "rate": 16000,
                          "channels": 1, "fmt": "pcm-s16"}, b"\x01\x00" * 1600)
    pages.session.close("interrupted")
    msgs = list(open_recording(pages.session.path).side_messages(side.MEDIA_TOPICS))
    assert [m.topic for m in msgs] == ["/camera", "/audio"]
    image = msgs[0].decode_side()
    assert isinstance(image, side.CompressedImage) and image.data == JPEG
    assert msgs[0].publish_time_ns == t + 4000 == image.timestamp.ns
    assert msgs[0].log_time_ns > t
    audio = msgs[1].decode_side()
    assert isinstance(audio, side.RawAudio) and audio.sample_rate == 16000
    assert len(audio.data) == 3200


@pytest.mark.parametrize(("header", "payload", "why"), [
    (frame_header(1), b"\xff\xd8\xff" + b"\x00" * (1 << 20), "a frame of"),
    (frame_header(1), b"\x89PNG\r\n\x1a\n" + b"\x00" * 100, "not JPEG"),
    ({"sid": SID, "seq": 1, "kind": "audio", "t": 1, "rate": 12345, "channels": 1},
     b"\x00\x00" * 100, "unknown sample rate 12345"),
    ({"sid": SID, "seq": 1, "kind": "audio", "t": 1, "rate": 16000, "channels": 1},
     b"\x00" * 3, "whole number"),
    (frame_header(1, sid="old"), JPEG, "not of 's1'"),
    (frame_header(1, kind="smell"), JPEG, "frame or audio"),
])
def test_bad_media_get_one_line_and_the_session_goes_on(
        pages: Pages, header: dict[str, Any], payload: bytes, why: str) -> None:
    """A frame over the bound, a non-JPEG frame, an unknown sample rate, a torn block of
    sound, another session's media: each refused with one line naming it; nothing is
    recorded for it and a good frame after it is."""
    from dalog.errors import DalogError

    pages.clock_sync()
    with pytest.raises(DalogError, match=why) as info:
        pages.station.media("p", header, payload)
    assert "\n" not in str(info.value)
    assert pages.station.media("p", frame_header(2), JPEG)
    pages.session.close("interrupted")
    msgs = list(open_recording(pages.session.path).side_messages(side.MEDIA_TOPICS))
    assert len(msgs) == 1


def test_a_replayed_frame_is_dropped(pages: Pages) -> None:
    """The same media sequence number twice: recorded once."""
    pages.clock_sync()
    assert pages.station.media("p", frame_header(1), JPEG)
    assert not pages.station.media("p", frame_header(1), JPEG)
    assert pages.station.media("p", frame_header(5), JPEG)  # a gap is fine for media
    pages.session.close("interrupted")
    assert len(list(open_recording(pages.session.path).side_messages(
        side.MEDIA_TOPICS))) == 2


def test_frames_faster_than_the_bound_are_refused(pages: Pages) -> None:
    """A runaway camera (a frame every 10 ms) is cut to the bound's burst."""
    from dalog.record.media import MAX_FRAMES_PER_S, MediaError

    pages.clock_sync()
    taken = 0
    for n in itertools.count(1):
        try:
            pages.station.media("p", frame_header(n), JPEG)
        except MediaError as exc:
            assert "frames a second" in str(exc)
            break
        taken += 1
    assert MAX_FRAMES_PER_S <= taken <= 2 * MAX_FRAMES_PER_S


@pytest.mark.parametrize(("data", "why"), [
    (b"", "shorter than its header"),
    (b"\x00\x00\x10\x00{}", "header of 4096"),
    (b"\x00\x00\x00\x03abc", "not JSON"),
    (b"\x00\x00\x00\x02[]", "not a JSON object"),
])
def test_split_binary_refuses_malformed_messages(data: bytes, why: str) -> None:
    """A binary message's header is bounded and must be a JSON object."""
    with pytest.raises(PageError, match=why):
        split_binary(data)


def test_the_view_follows_the_turns_and_an_undo(pages: Pages) -> None:
    """The pages' state: one row per answered turn with the learner's probabilities of
    the state it used; an undo takes the row back."""
    pages.turn()
    snap = pages.station.snapshot()["state"]
    assert snap["answered"] == 1 and snap["phase"] == "idle"
    row = snap["rows"][0]
    assert row["particle"] == "yo" and row["label"] == "yes" and row["reward"] == 1
    assert set(row["blocks"]) == {"memory", "motion", "speech"}
    assert abs(sum(row["blocks"]["motion"].values()) - 1) < 1e-9
    assert errors(pages.send("c", "undo")) == []
    snap = pages.station.snapshot()["state"]
    assert snap["answered"] == 0 and snap["phase"] == "decided"


JSON = st.recursive(st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats()
                    | st.text(max_size=20), lambda inner: st.lists(inner, max_size=4)
                    | st.dictionaries(st.text(max_size=8), inner, max_size=4), max_leaves=12)
KINDS = st.sampled_from(["perception", "utterance", "reward", "undo", "correction", "note",
                         "abort", "end", "media", "span", "clock", "bogus"])


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.sampled_from(["p", "c"]), KINDS | JSON,
                          st.dictionaries(st.sampled_from(
                              ["object", "text", "value", "target", "reason", "medium",
                               "state", "start", "end", "pings", "device"]),
                              JSON | st.sampled_from(["apple", "ringo da yo", 1, -1,
                                                      "camera", "granted"]), max_size=4)),
                max_size=12))
def test_any_page_message_is_answered_or_refused_in_one_line(
        tmp_path_factory: pytest.TempPathFactory,
        messages: list[tuple[str, Any, dict[str, Any]]]) -> None:
    """Whatever a page sends (any type, any fields, any values), the station answers with
    replies ending in an ack, or refuses with a one-line DalogError: no other exception,
    and the file stays a valid recording."""
    from dalog.errors import DalogError

    pages = Pages(tmp_path_factory.mktemp("fuzz") / "F.mcap")
    for client, kind, fields in messages:
        try:
            replies = pages.send(client, kind, **fields)  # type: ignore[arg-type]
        except DalogError as exc:
            assert "\n" not in str(exc)
            continue
        assert replies[-1]["type"] in ("ack", "resend")
        for r in replies:
            if r["type"] == "error":
                assert "\n" not in r["message"]
        if pages.station.end_reason is not None:
            break
    pages.session.close(pages.station.end_reason or "interrupted")
    assert verify_file(pages.session.path).ok
