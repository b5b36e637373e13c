"""The live session's previous write path, kept as the baseline of the live benchmarks.

Before issue 12.2/13.4, :meth:`dalog.record.session.Session._emit` wrote an input and its derived
events one ``RecordingWriter.write`` at a time: one chunk, one flush and (``--fsync``)
one sync per message, 7 per turn. :func:`per_message` puts that path back into
:class:`dalog.record.session.Session` (the rest of the session, the learner and the writer are
today's), so a benchmark measures both in the same run.

``python benchmarks/baseline_session.py ARGS...`` runs ``dalog ARGS...`` with the
baseline path (e.g. ``record --jsonl -o x.mcap -p B``), for benchmarks that time the
command line in a subprocess.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator, Sequence

from dalog import events as ev
from dalog.record.session import Session, _storage_error
from dalog.run import signals


def _emit_per_message(self: Session, events: Sequence[ev.Event]) -> None:
    """dalog 0.2's ``Session._emit``: one write (chunk, flush, sync) per event."""
    now = self._clock()
    writer = self._writer
    with signals.deferred():
        try:
            for e in events:
                writer.write(e, now)
        except OSError as exc:
            self._broken = _storage_error(self.path, exc, "write")
            self._release()
            raise self._broken from None
        for e in events:
            if isinstance(e, ev.Decision):
                self._decision_time = now
        for listener in tuple(self._listeners):
            for e in events:
                listener(e, now)


class PerMessageSession(Session):
    """A :class:`Session` that writes a message at a time (the baseline)."""

    _emit = _emit_per_message


@contextlib.contextmanager
def per_message() -> Iterator[None]:
    """Within the block, every :class:`Session` writes a message at a time."""
    current = Session._emit
    Session._emit = _emit_per_message  # type: ignore[method-assign]
    try:
        yield
    finally:
        Session._emit = current  # type: ignore[method-assign]


__all__ = ["PerMessageSession", "per_message"]

if __name__ == "__main__":
    from dalog.cli import main

    with per_message():
        main(sys.argv[1:])
