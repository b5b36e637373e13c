"""``dalog study --replay S20.mcap``: a recorded session played back in the two pages.

The pages are the study's own, read-only: the participant page's robot answers each
decision as it did, the console's plots grow turn by turn, and the camera and sound go
to the console as they were recorded. The file's messages are played in file order at
their own pace (the gaps between log times, divided by ``speed``; a gap longer than
:data:`MAX_GAP_S` seconds is cut to it, and said so on the console). Nothing is written.

:class:`ReplayStation` answers the pages as :class:`~.station.Station` does, refusing
every input; :func:`play` is the player, :func:`serve_replay` the server.
"""

from __future__ import annotations

import asyncio
import json
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from dalog import events as ev
from dalog.events import side
from dalog.mcap import Message, RawMessage, open_recording
from dalog.record.drivers.study._station import Page, PageError, snapshot_of
from dalog.record.drivers.study._view import StudyView

#: The longest pause a replay waits (seconds, after ``speed``).
MAX_GAP_S: Final = 5.0


@dataclass
class ReplayStation:
    """A recording's pages, read-only (the interface of :class:`~.station.Station`)."""

    path: Path
    start: ev.SessionStart
    sid: str
    pages: dict[str, Page] = field(default_factory=dict)
    notes: list[dict[str, Any]] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    media_counts: dict[str, int] = field(default_factory=dict)
    end_reason: None = None
    done: bool = False

    def __post_init__(self) -> None:
        self.view = StudyView(self.start)

    @property
    def closed(self) -> bool:
        return self.done

    def info(self) -> dict[str, Any]:
        return {"sid": self.sid, "participant": self.start.participant,
                "objects": list(self.start.world.objects), "file": str(self.path),
                "replay": True}

    def hello(self, msg: dict[str, Any]) -> dict[str, Any]:
        role = msg.get("role")
        if role not in ("participant", "console") or msg.get("sid") != self.sid:
            raise PageError("a page of another session: reload it")
        client = str(msg.get("client"))
        page = self.pages.setdefault(client, Page(client, role))
        page.connected = True
        return {"type": "welcome", "sid": self.sid, "ack": 0, "media_ack": 0,
                "readonly": True, **self.snapshot()}

    def message(self, client: str, msg: Any) -> list[dict[str, Any]]:
        raise PageError("a replay: the pages are read-only and nothing is recorded")

    def media(self, client: str, header: dict[str, Any], payload: bytes) -> bool:
        raise PageError("a replay records no media")

    def take_control(self, client: str) -> None:
        raise PageError("a replay has no control")

    def disconnect(self, client: str) -> None:
        if client in self.pages:
            self.pages[client].connected = False

    def page_error(self, client: str, message: str) -> None:
        self.errors.append(f"{client}: {message}")

    def snapshot(self) -> dict[str, Any]:
        return snapshot_of(self.view, file=self.path, can_undo=False,
                           pages=self.pages.values(), controller=None, notes=self.notes,
                           media=self.media_counts, errors=self.errors, closed=self.done,
                           replay=True, replay_done=self.done)


def binary(kind: str, payload: bytes, **header: Any) -> bytes:
    """A media message to a page: the same framing as a page's to the server."""
    head = json.dumps({"kind": kind, **header}).encode()
    return struct.pack(">I", len(head)) + head + payload


async def play(station: ReplayStation, send_state: Callable[[], Any],
               send_bytes: Callable[[bytes], Any], *, speed: float = 1.0) -> None:
    """Play the file into ``station`` at its own pace; the pages get each change."""
    last: int | None = None
    for m in open_recording(station.path).messages_skipping(side.SIDE_TOPICS, warn=False):
        t = m.log_time_ns
        if last is not None and t > last:
            gap = (t - last) / 1e9 / speed
            if gap > MAX_GAP_S:
                station.errors.append(f"a pause of {gap:.0f} s cut to {MAX_GAP_S:.0f} s")
                gap = MAX_GAP_S
            await asyncio.sleep(gap)
        last = t
        if isinstance(m, Message):
            station.view.on_event(m.event, t)
            if ev.is_input(m.event) or isinstance(m.event, ev.Decision):
                await send_state()
            continue
        assert isinstance(m, RawMessage)
        msg = m.decode_side()
        if isinstance(msg, side.CompressedImage | side.CompressedVideo):
            station.media_counts["frame"] = station.media_counts.get("frame", 0) + 1
            await send_bytes(binary("frame", msg.data, fmt=msg.format, t=m.publish_time_ns))
        elif isinstance(msg, side.RawAudio):
            station.media_counts["audio"] = station.media_counts.get("audio", 0) + 1
            await send_bytes(binary("audio", msg.data, rate=msg.sample_rate,
                                    channels=msg.number_of_channels, t=m.publish_time_ns))
        elif isinstance(msg, side.Note):
            station.notes.append({"turn": msg.turn, "kind": msg.kind, "text": msg.text,
                                  "time_ns": t})
            await send_state()
    station.done = True
    await send_state()
