"""File-level operations that join the MCAP adapter to the pure transforms."""

from __future__ import annotations

from pathlib import Path

import msgspec

from dalog.info import RecordingInfo, summarize
from dalog.mcap import open_recording


def summarize_file(path: str | Path) -> RecordingInfo:
    """The summary of one recording (finished or not)."""
    rec = open_recording(path)
    info = summarize((m.event for m in rec.messages()), file=str(path))
    # Whether the file is finished is only known once its stream has been read.
    return msgspec.structs.replace(info, finished=rec.finished,
                                   trailing_bytes=rec.trailing_bytes)
