"""A recording's camera and sound on the rerun timeline, beside its turns.

Frames go to ``/camera`` (JPEG as ``EncodedImage``, H.264 as ``VideoStream``) at their
capture time and at the turn they came in, so selecting a turn shows the camera as it was
then. The sound is drawn, not played (rerun has no audio): ``/audio/level`` is the RMS
level of each block and ``/audio/speech`` is 1 inside each utterance's span (from
``/utterance/span``) and 0 outside, on the ``time`` timeline. Read from the file's side
streams (:mod:`dalog.events.side`); a file without them logs nothing here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Final

import numpy as np
import rerun as rr

from dalog import events as ev
from dalog.events import side
from dalog.mcap import Message, RawMessage, open_recording, summary_topics
from dalog.view.sinks import TIMELINE_TIME, TIMELINE_TURN

CAMERA: Final = "/camera"
LEVEL: Final = "/audio/level"
SPEECH: Final = "/audio/speech"
_TOPICS: Final = frozenset({"/camera", "/audio", "/utterance/span"})


def has_media(path: Path) -> bool:
    """Whether the file holds camera frames or sound (from its summary when finished)."""
    topics = summary_topics(path)
    if topics is not None:
        return bool(topics & side.MEDIA_TOPICS)
    return any(m.topic in side.MEDIA_TOPICS
               for m in open_recording(path).side_messages(side.MEDIA_TOPICS, warn=False))


def _at(rec: rr.RecordingStream, turn: int, t: int) -> None:
    rec.set_time(TIMELINE_TURN, sequence=turn)
    rec.set_time(TIMELINE_TIME, timestamp=np.datetime64(t, "ns"))


def _level(data: bytes) -> float:
    samples = np.frombuffer(data, dtype="<i2").astype(np.float64) / 32768.0
    return float(np.sqrt(np.mean(samples**2))) if samples.size else 0.0


def log_media(rec: rr.RecordingStream, path: Path) -> int:
    """Log the camera and sound of ``path`` into ``rec``; returns the messages logged."""
    turn, logged, video = 0, 0, False
    for m in open_recording(path).messages_skipping(_TOPICS, warn=False):
        if isinstance(m, Message):
            if isinstance(m.event, ev.Perception):
                turn = m.event.turn
            continue
        assert isinstance(m, RawMessage)
        msg = m.decode_side()
        if isinstance(msg, side.CompressedImage):
            _at(rec, turn, m.publish_time_ns)
            rec.log(CAMERA, rr.EncodedImage(contents=msg.data, media_type="image/jpeg"))
        elif isinstance(msg, side.CompressedVideo) and msg.format == "h264":
            if not video:
                rec.log(CAMERA, rr.VideoStream(codec=rr.VideoCodec.H264), static=True)
                video = True
            _at(rec, turn, m.publish_time_ns)
            rec.log(CAMERA, rr.VideoStream.from_fields(sample=msg.data))
        elif isinstance(msg, side.RawAudio):
            _at(rec, turn, m.publish_time_ns)
            rec.log(LEVEL, rr.Scalars(_level(msg.data)))
        elif isinstance(msg, side.SpeechSpan):
            for t, v in ((msg.start.ns - 1, 0.0), (msg.start.ns, 1.0), (msg.end.ns, 1.0),
                         (msg.end.ns + 1, 0.0)):
                _at(rec, msg.turn, t)
                rec.log(SPEECH, rr.Scalars(v))
        else:
            continue
        logged += 1
    return logged
