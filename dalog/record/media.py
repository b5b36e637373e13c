"""The bounds on what a session takes from a camera and a microphone: pure, no clock.

A robot (line protocol, Python API) or a study page sends frames and blocks of sound; a
session records them on its side streams (:mod:`dalog.events.side`). Each is checked here
first, so a bad or runaway source gets one line saying what is wrong and the session goes
on without that message (decided here):

* a **frame** is at most :data:`MAX_FRAME_BYTES`; a ``jpeg`` frame must start with JPEG's
  start-of-image marker; at most :data:`MAX_FRAMES_PER_S` frames a second on average, with
  a burst of as many (a token bucket);
* a **block of sound** is ``pcm-s16`` (interleaved little-endian 16-bit samples), at a
  rate of :data:`SAMPLE_RATES`, with 1 or 2 channels, a whole number of sample frames, at
  most one second long; at most :data:`AUDIO_SPEEDUP` times real time on average, with a
  burst of that many seconds (a page catching up after a stall is taken; a loop is not).

Times are the caller's (nanoseconds, the session's clock): the gate never reads a clock.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Final

from dalog.errors import DalogError

MAX_FRAME_BYTES: Final = 1 << 20
MAX_FRAMES_PER_S: Final = 30
SAMPLE_RATES: Final = (8000, 11025, 16000, 22050, 24000, 32000, 44100, 48000)
AUDIO_SPEEDUP: Final = 4
VIDEO_FORMATS: Final = ("jpeg", "h264", "vp8", "vp9", "av1")
_JPEG_SOI: Final = b"\xff\xd8\xff"


class MediaError(DalogError):
    """A camera frame or a block of sound outside the bounds (one line; nothing recorded)."""


@dataclass
class _Bucket:
    """A token bucket: ``rate`` tokens a second, at most ``capacity`` saved."""

    rate: float
    capacity: float
    tokens: float = 0.0
    at: int | None = None  # the time of the last take (None: full, never used)

    def take(self, amount: float, now_ns: int) -> bool:
        if self.at is None:
            self.tokens, self.at = self.capacity, now_ns
        elapsed = max(now_ns - self.at, 0) / 1e9
        self.tokens = min(self.capacity, self.tokens + elapsed * self.rate)
        self.at = max(self.at, now_ns)
        if amount > self.tokens + 1e-9:  # (sums of tenths of a second round)
            return False
        self.tokens -= amount
        return True


@dataclass
class MediaGate:
    """Checks frames and blocks of sound of one session against the bounds."""

    frames: _Bucket = field(default_factory=lambda: _Bucket(MAX_FRAMES_PER_S,
                                                            MAX_FRAMES_PER_S))
    sound: _Bucket = field(default_factory=lambda: _Bucket(AUDIO_SPEEDUP, AUDIO_SPEEDUP))

    def frame(self, data: bytes, fmt: str, now_ns: int) -> None:
        """Raise :class:`MediaError` unless ``data`` is a frame to record now."""
        if fmt not in VIDEO_FORMATS:
            raise MediaError(f"camera: unknown frame format {fmt!r} (known: "
                             f"{', '.join(VIDEO_FORMATS)})")
        if not data:
            raise MediaError("camera: an empty frame")
        if len(data) > MAX_FRAME_BYTES:
            raise MediaError(f"camera: a frame of {len(data)} bytes (limit "
                             f"{MAX_FRAME_BYTES})")
        if fmt == "jpeg" and not data.startswith(_JPEG_SOI):
            raise MediaError("camera: a jpeg frame that is not JPEG (no start-of-image "
                             "marker)")
        if not self.frames.take(1, now_ns):
            raise MediaError(f"camera: more than {MAX_FRAMES_PER_S} frames a second")

    def audio(self, data: bytes, fmt: str, sample_rate: int, channels: int,
              now_ns: int) -> None:
        """Raise :class:`MediaError` unless ``data`` is a block of sound to record now."""
        if fmt != "pcm-s16":
            raise MediaError(f"audio: unknown format {fmt!r} (known: pcm-s16)")
        if sample_rate not in SAMPLE_RATES:
            raise MediaError(f"audio: unknown sample rate {sample_rate!r} (known: "
                             f"{', '.join(map(str, SAMPLE_RATES))})")
        if channels not in (1, 2):
            raise MediaError(f"audio: {channels!r} channels (1 or 2)")
        frame = 2 * channels
        if not data or len(data) % frame:
            raise MediaError(f"audio: {len(data)} bytes is not a whole number of "
                             f"{frame}-byte sample frames")
        seconds = len(data) / frame / sample_rate
        if seconds > 1:
            raise MediaError(f"audio: a block of {seconds:.2f} s (limit 1 s)")
        if not self.sound.take(seconds, now_ns):
            raise MediaError(f"audio: sound faster than {AUDIO_SPEEDUP}x real time")
