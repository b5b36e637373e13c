"""Side streams: what a session records beside its events, which no reducer ever reads.

A study session records more than the turn protocol: the experimenter's notes (and the
reason of an abort), whether the participant's camera and microphone were granted, the
clock offset of each page, the span of each spoken utterance, and the camera frames and
sound themselves. These are *side streams*: messages on their own topics, written in file
order with the events (so they are durable the moment they happen, like an input), but
never part of the event stream: they carry no ``seq``, the turn protocol never sees them,
and ``replay``, ``verify``, ``sweep`` and the analyses ignore them; ``replay`` copies them
through unchanged.

Each side message says the turn it was recorded in (``turn``; 0 before the first
perception), so the sound of turn N is found from the turn. Media messages use Foxglove's
own schemas (``foxglove.CompressedImage``, ``foxglove.CompressedVideo``,
``foxglove.RawAudio``, JSON-encoded, their ``data`` base64 in the file as Foxglove's JSON
schemas say; pages send them as binary WebSocket messages). Their times (decided here):

* the MCAP **log time** is the server's receive time;
* the MCAP **publish time** and the message's ``timestamp`` are the capture time, the
  page's clock moved onto the server's by the offset recorded on ``/media/clock`` for that
  page (so the page's own capture time is ``publish_time - offset_ns``).

The dalog side schemas are Structs here, defined once like the events (``schemas/`` holds
them); the Foxglove ones are bundled in ``dalog/data/foxglove/`` as Foxglove publishes them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import Annotated, Final, Literal

import msgspec

from dalog.events.types import LIMITS, MAX_SAFE_INT, Count, Id, Text

Medium = Literal["camera", "microphone"]
#: What became of a page's request for a medium.
MediaState = Literal["granted", "refused", "unavailable", "stopped"]


class Timestamp(msgspec.Struct, frozen=True):
    """Foxglove's time: seconds and nanoseconds."""

    sec: Annotated[int, msgspec.Meta(ge=0)]
    nsec: Annotated[int, msgspec.Meta(ge=0, le=999_999_999)]

    @classmethod
    def of(cls, ns: int) -> Timestamp:
        return cls(ns // 1_000_000_000, ns % 1_000_000_000)

    @property
    def ns(self) -> int:
        return self.sec * 1_000_000_000 + self.nsec


class SideMessage(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Base of dalog's side messages: the turn of the session they were recorded in."""

    turn: Count


class Note(SideMessage, frozen=True):
    """An experimenter's timestamped note; ``kind == "abort"`` is the reason of an abort
    (the session then ends with ``operator_quit``)."""

    text: Text
    kind: Literal["note", "abort"] = "note"
    client: Id = ""


class MediaStatus(SideMessage, frozen=True):
    """A page's camera or microphone: granted (with the device and how it is encoded),
    refused by the participant, unavailable, or stopped. A refusal ends nothing: the
    session goes on without that medium."""

    medium: Medium
    state: MediaState
    device: Id = ""
    #: jpeg or h264 (camera), pcm-s16 (microphone)
    encoding: Annotated[str, msgspec.Meta(max_length=LIMITS["name"])] = ""
    detail: Text = ""
    client: Id = ""


class ClockSync(SideMessage, frozen=True):
    """A page's clock against the server's, measured at connect: server time = page time
    + ``offset_ns``, within ``error_bound_ns`` (half the best of ``pings`` round trips)."""

    client: Id
    #: (pages give their clock as Unix time, so the offset is a clock's error: small)
    offset_ns: Annotated[int, msgspec.Meta(ge=-MAX_SAFE_INT, le=MAX_SAFE_INT)]
    error_bound_ns: Count
    pings: Count


class SpeechSpan(SideMessage, frozen=True):
    """Where an utterance of ``turn`` is in the sound on ``/audio`` (server clock)."""

    start: Timestamp
    end: Timestamp
    client: Id = ""


class CompressedImage(msgspec.Struct, frozen=True):
    """``foxglove.CompressedImage``: one JPEG frame."""

    timestamp: Timestamp
    frame_id: str
    data: bytes
    format: str


class CompressedVideo(msgspec.Struct, frozen=True):
    """``foxglove.CompressedVideo``: one encoded video frame."""

    timestamp: Timestamp
    frame_id: str
    data: bytes
    format: str


class RawAudio(msgspec.Struct, frozen=True):
    """``foxglove.RawAudio``: a block of interleaved little-endian samples."""

    timestamp: Timestamp
    data: bytes
    format: str
    sample_rate: Annotated[int, msgspec.Meta(ge=0)]
    number_of_channels: Annotated[int, msgspec.Meta(ge=0)]


Media = CompressedImage | CompressedVideo | RawAudio
Side = Note | MediaStatus | ClockSync | SpeechSpan | Media

#: dalog's own side message types (their schemas are generated into ``schemas/``).
DALOG_SIDE_TYPES: Final[tuple[type[SideMessage], ...]] = (Note, MediaStatus, ClockSync,
                                                          SpeechSpan)
MEDIA_TYPES: Final[tuple[type[msgspec.Struct], ...]] = (CompressedImage, CompressedVideo,
                                                        RawAudio)


@dataclass(frozen=True)
class SideStream:
    """One side message type: its topic, schema name and Struct."""

    topic: str
    schema: str
    cls: type[msgspec.Struct]

    @property
    def media(self) -> bool:
        return self.cls in MEDIA_TYPES


#: Every side stream, by schema name. ``/camera`` takes either image schema (a session
#: writes the one its page could encode; the session start's metadata says which).
STREAMS: Final[dict[str, SideStream]] = {s.schema: s for s in (
    SideStream("/note", "dalog.Note", Note),
    SideStream("/media/status", "dalog.MediaStatus", MediaStatus),
    SideStream("/media/clock", "dalog.ClockSync", ClockSync),
    SideStream("/utterance/span", "dalog.SpeechSpan", SpeechSpan),
    SideStream("/camera", "foxglove.CompressedImage", CompressedImage),
    SideStream("/camera", "foxglove.CompressedVideo", CompressedVideo),
    SideStream("/audio", "foxglove.RawAudio", RawAudio),
)}
STREAM_OF: Final[dict[type[msgspec.Struct], SideStream]] = {s.cls: s for s in STREAMS.values()}
#: Every side topic.
SIDE_TOPICS: Final[frozenset[str]] = frozenset(s.topic for s in STREAMS.values())
MEDIA_TOPICS: Final[frozenset[str]] = frozenset(s.topic for s in STREAMS.values() if s.media)

_ENCODE = msgspec.json.Encoder().encode


def encode(message: Side) -> bytes:
    """The message bytes of a side message (compact JSON; media ``data`` in base64)."""
    return _ENCODE(message)


@cache
def _decoder(schema: str) -> msgspec.json.Decoder[msgspec.Struct]:
    return msgspec.json.Decoder(STREAMS[schema].cls)


def decode(schema: str, data: bytes) -> Side:
    """A side message of ``schema`` decoded and validated (``msgspec.ValidationError``)."""
    message: Side = _decoder(schema).decode(data)  # type: ignore[assignment]
    return message


@cache
def schema_bytes(schema: str) -> bytes:
    """The JSON Schema stored in MCAP for a side stream: Foxglove's own for media (bundled),
    generated from the Struct for dalog's."""
    stream = STREAMS[schema]
    if stream.media:
        name = schema.removeprefix("foxglove.") + ".json"
        return resources.files("dalog").joinpath("data", "foxglove", name).read_bytes()
    from dalog.events import codec

    return codec.schema_bytes(stream.cls)
