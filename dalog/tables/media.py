"""The ``media`` table: one row per side-stream message of a recording (notes, media
status, clock offsets, speech spans, camera frames, blocks of sound), with its times and
sizes and never its bytes (docs/DATA.md). Frames and sound are read from the file when
needed: ``Recording.side_messages``."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any, Final

import polars as pl

from dalog.events import side
from dalog.mcap import open_recording, summary_topics

INT: Final = pl.Int64()
STR: Final = pl.String()
TIME: Final = pl.Datetime("ns", "UTC")

SCHEMA: Final = pl.Schema({
    "file": STR, "topic": STR, "schema": STR, "turn": INT, "log_time": TIME,
    "capture_time": TIME, "bytes": INT, "format": STR, "sample_rate": INT,
    "channels": INT, "samples": INT})


def _row(file: str, topic: str, schema: str, message: side.Side, raw_bytes: int,
         log_time: int, capture: int) -> tuple[Any, ...]:
    turn = message.turn if isinstance(message, side.SideMessage) else None
    fmt = rate = channels = samples = None
    size = raw_bytes
    if isinstance(message, side.CompressedImage | side.CompressedVideo):
        fmt, size = message.format, len(message.data)
    elif isinstance(message, side.RawAudio):
        fmt, size = message.format, len(message.data)
        rate, channels = message.sample_rate, message.number_of_channels
        samples = len(message.data) // (2 * max(channels, 1))
    elif isinstance(message, side.MediaStatus):
        fmt = message.encoding or None
    return (file, topic, schema, turn, log_time, capture, size, fmt, rate, channels,
            samples)


def media_frame(paths: Iterable[str | Path]) -> pl.DataFrame:
    """The media table of the recordings at ``paths`` (keyed by file name)."""
    rows = []
    for path in paths:
        topics = summary_topics(path)
        if topics is not None and not topics & side.SIDE_TOPICS:
            continue  # a finished file without side streams: nothing to read again
        name = Path(path).name
        for m in open_recording(path).side_messages():
            rows.append(_row(name, m.topic, m.schema, m.decode_side(), len(m.data),
                             m.log_time_ns, m.publish_time_ns))
    return pl.DataFrame(rows, schema=SCHEMA, orient="row")
