"""``dalog recover``: a finished, indexed copy of a recording, as far as it reads.

The source is read as a stream (bounded memory) by the same checked reader every command
uses; the copy is a bulk file written through :class:`dalog.run.fsio.AtomicFile` (nothing
appears at the output unless it is complete, and never over the source, by inode). What
the copy holds is what that check accepts: every whole group up to the end, or up to the
first violation (damaged bytes, a broken rule), where the copy stops: so the copy always
reads. The side streams up to there are copied too. The report says what was not copied:
the trailing bytes of the incomplete group a crash left, and where and why the copy
stopped, so a loss is never silent. A source with no session start is refused. A lenient
read (``--lenient``) copies past a violation instead, and warns: its copy then reads only
leniently too.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from dalog.errors import ProtocolError
from dalog.events.side import SIDE_TOPICS
from dalog.mcap._reader import RawMessage, open_recording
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
    #: why the copy stopped before the end of the source (None: it did not)
    stopped: str | None = None

    def line(self) -> str:
        """One line for the terminal."""
        lost = "".join(f"; lost damaged bytes {a}-{b} ({b - a} bytes)" for a, b in self.lost)
        stop = "" if self.stopped is None else f"; stopped there, the rest dropped: {self.stopped}"
        return (f"{self.dst}: {self.messages} messages kept, {self.trailing_bytes} trailing "
                f"bytes of an incomplete group dropped{lost}{stop}")


def recover(src: str | os.PathLike[str], dst: str | os.PathLike[str], *,
            overwrite: bool = False) -> RecoverReport:
    """Write a finished, indexed (bulk) copy of every complete message of ``src`` to
    ``dst``. Never writes over ``src``; an existing ``dst`` is refused unless
    ``overwrite``; nothing is written to ``dst`` if ``src`` has an error."""
    src_path, dst_path = Path(src), Path(dst)
    recording = open_recording(src_path)  # (strict unless --lenient / DALOG_LENIENT)
    stopped: str | None = None
    with RecordingWriter(dst_path, mode="bulk", validate=False, overwrite=overwrite,
                         inputs=[src_path]) as writer:
        wrote_start = False
        try:
            for m in recording.messages_skipping(SIDE_TOPICS, warn=False):
                if isinstance(m, RawMessage):
                    writer.write_side_raw(m.schema, m.data, m.log_time_ns, m.publish_time_ns)
                else:
                    writer.write(m.event, m.log_time_ns)
                    wrote_start = True
        except ProtocolError as exc:
            if not wrote_start:
                raise
            stopped = str(exc).removeprefix(f"{src_path}: ").split("; 'dalog recover'")[0]
    skipped = recording.skipped if stopped is None else []
    return RecoverReport(src=src_path, dst=dst_path, messages=writer.messages_written,
                         trailing_bytes=recording.trailing_bytes,
                         was_finished=recording.finished, lost=tuple(skipped),
                         stopped=stopped)
