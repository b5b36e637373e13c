"""Fuzz targets: dalog's MCAP reader and its protocol line parser, for atheris
(``make fuzz``, tests/fuzz/run.py) and for the regression test of what it found.

Each target takes any bytes and must end in one of dalog's own errors (a
:class:`~dalog.errors.DalogError`: one line for the user) or read them: any other
exception is a crash, an input that takes more than libFuzzer's ``-timeout`` a hang.
"""

from __future__ import annotations

import contextlib
import io
import json
import tempfile
import warnings
from pathlib import Path
from typing import Any

from dalog.errors import DalogError

#: topics read undecoded (the raw paths: seq read off the bytes, side streams)
_RAW = ("/learner/q", "/camera", "/audio", "/note")


def read_mcap(data: bytes) -> None:
    """Read ``data`` as a recording, strictly and leniently, every way dalog reads."""
    from dalog.mcap import open_recording

    for lenient in (False, True):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                rec = open_recording(io.BytesIO(data), lenient=lenient)
                for m in rec.messages_skipping(_RAW, warn=False):
                    if getattr(m, "is_side", False):
                        m.decode_side()  # type: ignore[union-attr]
                for _ in open_recording(io.BytesIO(data), lenient=lenient).events():
                    pass
            except DalogError:
                pass


class _Lines:
    """A live session and a study station, fed one line each."""

    def __init__(self) -> None:
        from dalog.record.drivers.study._station import Station
        from dalog.record.session import Session

        self.dir = tempfile.TemporaryDirectory(prefix="dalog-fuzz-")
        self.session = Session(Path(self.dir.name) / "f.mcap", participant="F", seed=1)
        self.station = Station(self.session, "s")
        self.station.hello({"sid": "s", "client": "p", "role": "participant"})
        self.station.hello({"sid": "s", "client": "c", "role": "console"})
        self.n = 0

    def feed(self, data: bytes) -> None:
        from dalog.record.drivers import jsonl

        if self.session.closed or self.n > 5000:  # a fresh session now and then
            self.__init__()  # type: ignore[misc]
        self.n += 1
        try:
            msg = jsonl._decode(data.strip())
            jsonl.handle(self.session, msg)
        except DalogError:
            pass
        try:
            page: Any = json.loads(data)
        except (ValueError, RecursionError):
            return
        if isinstance(page, dict):
            client = "c" if self.n % 2 else "p"
            page.update(sid="s", client=client, seq=self.station.sequencer.last.get(client,
                                                                                     0) + 1)
            with contextlib.suppress(DalogError):
                self.station.message(client, page)
        try:
            from dalog.record.drivers.study._station import split_binary

            split_binary(data)
        except DalogError:
            pass


_LINES: _Lines | None = None


def parse_line(data: bytes) -> None:
    """One protocol line (and the same bytes as a study page's message)."""
    global _LINES
    if _LINES is None:
        _LINES = _Lines()
    _LINES.feed(data)


TARGETS = {"mcap": read_mcap, "lines": parse_line}
