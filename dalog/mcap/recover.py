"""``dalog recover``: a finished, indexed copy of every complete message of a recording.

The source is read as a stream (bounded memory); the copy is a bulk file written through
:class:`dalog.run.fsio.AtomicFile` (nothing appears at the output unless it is complete, and
never over the source, by inode). The report says what was not copied: the trailing bytes
of the incomplete group a crash left, and the byte ranges of damaged records the reader
skipped (it resynchronised on the next whole chunk), so a loss is never silent.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from dalog.mcap._reader import open_recording
from dalog.mcap._writer import RecordingWriter


@dataclass(frozen=True)
class RecoverReport:
    """What :func:`recover` did."""

    src: Path
    dst: Path
    messages: int
    trailing_bytes: int
    was_finished: bool
    #: byte ranges (start, end) of the source that were damaged and skipped
    lost: tuple[tuple[int, int], ...] = ()

    def line(self) -> str:
        """One line for the terminal."""
        lost = "".join(f"; lost damaged bytes {a}-{b} ({b - a} bytes)" for a, b in self.lost)
        return (f"{self.dst}: {self.messages} messages kept, {self.trailing_bytes} trailing "
                f"bytes of an incomplete group dropped{lost}")


def recover(src: str | os.PathLike[str], dst: str | os.PathLike[str], *,
            overwrite: bool = False) -> RecoverReport:
    """Write a finished, indexed (bulk) copy of every complete message of ``src`` to
    ``dst``. Never writes over ``src``; an existing ``dst`` is refused unless
    ``overwrite``; nothing is written to ``dst`` if ``src`` has an error."""
    src_path, dst_path = Path(src), Path(dst)
    recording = open_recording(src_path)
    with RecordingWriter(dst_path, mode="bulk", validate=False, overwrite=overwrite,
                         inputs=[src_path]) as writer:
        for message in recording.messages(warn=False):
            writer.write(message.event, message.log_time_ns)
    return RecoverReport(src=src_path, dst=dst_path, messages=writer.messages_written,
                         trailing_bytes=recording.trailing_bytes,
                         was_finished=recording.finished, lost=tuple(recording.skipped))
