"""What indexed MCAP readers see in a file: mcap's own seeking reader (``make_reader``),
the way Foxglove, ``mcap`` tools and rerun read a finished file (summary, chunk indexes,
message indexes; no linear scan). dalog itself reads linearly (:mod:`dalog.mcap._reader`);
this is the check that other tools see the same."""

from __future__ import annotations

import os

from mcap.reader import make_reader

from dalog.errors import FileFormatError
from dalog.mcap._source import open_path


def indexed_message_count(path: str | os.PathLike[str]) -> int:
    """The number of messages mcap's indexed reader yields (FileFormatError if it cannot
    read the file: no footer or summary, e.g. a crashed live file before recover)."""
    try:
        with open_path(path) as f:
            reader = make_reader(f, validate_crcs=True)
            if reader.get_summary() is None:
                raise FileFormatError(f"{os.fspath(path)}: no summary: indexed readers see "
                                      "nothing (run dalog recover)")
            return sum(1 for _ in reader.iter_messages(log_time_order=False))
    except FileFormatError:
        raise
    except Exception as exc:  # mcap's own errors, whatever they are
        raise FileFormatError(f"{os.fspath(path)}: mcap's indexed reader fails: "
                              f"{type(exc).__name__}: {exc}") from None


def summary_topics(path: str | os.PathLike[str]) -> set[str] | None:
    """The topics of a finished file's channels, from its summary alone (None: no
    summary to read, e.g. an unfinished live file, or one mcap cannot read)."""
    try:
        with open_path(path) as f:
            summary = make_reader(f).get_summary()
    except Exception:  # mcap's own errors: the caller reads the file linearly instead
        return None
    return None if summary is None else {c.topic for c in summary.channels.values()}
