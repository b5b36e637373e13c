"""Where a :class:`~dalog.view.fold.Fold` writes: whole files in columns, live sessions
row by row. Both give a recording the same data (a test compares them)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
import numpy.typing as npt
import rerun as rr

from dalog.view.style import DEFAULT_TEXT, LEVEL_COLORS, TextMode, rgba, shown_text

TIMELINE_TURN: Final = "turn"
TIMELINE_TIME: Final = "time"


@dataclass
class _Series:
    turns: list[int] = field(default_factory=list)
    times: list[int] = field(default_factory=list)
    values: list[float] = field(default_factory=list)


@dataclass
class _Log:
    turns: list[int] = field(default_factory=list)
    times: list[int] = field(default_factory=list)
    text: list[str] = field(default_factory=list)
    levels: list[str] = field(default_factory=list)
    colors: list[int] = field(default_factory=list)


def _level_color(level: str) -> int:
    return rgba(LEVEL_COLORS.get(level, DEFAULT_TEXT))


class Columns:
    """Accumulates every series of a session, then sends each with one ``send_columns``."""

    def __init__(self, rec: rr.RecordingStream, mode: TextMode = TextMode.native) -> None:
        self.rec = rec
        self.mode = mode
        self.series: dict[str, _Series] = {}
        self.logs: dict[str, _Log] = {}

    def static(self, path: str, *archetypes: Any) -> None:
        self.rec.log(path, *archetypes, static=True)

    def scalar(self, path: str, turn: int, t: int, value: float) -> None:
        s = self.series.get(path)
        if s is None:
            s = self.series[path] = _Series()
        s.turns.append(turn)
        s.times.append(t)
        s.values.append(value)

    def text(self, turn: int, t: int, text: str, level: str, path: str = "/log") -> None:
        log = self.logs.get(path)
        if log is None:
            log = self.logs[path] = _Log()
        log.turns.append(turn)
        log.times.append(t)
        log.text.append(shown_text(text, self.mode))
        log.levels.append(level)
        log.colors.append(_level_color(level))

    def retract(self, points: list[tuple[str, int]]) -> None:
        """Take back the last point of each (path, turn) (an undone reward's)."""
        for path, turn in reversed(points):
            s = self.series.get(path)
            if s is not None and s.turns and s.turns[-1] == turn:
                s.turns.pop()
                s.times.pop()
                s.values.pop()

    def send(self) -> None:
        """Send every series and log accumulated so far (then forget them)."""
        rec = self.rec
        for path, s in self.series.items():
            rec.send_columns(path, indexes=_indexes(s.turns, s.times),
                             columns=rr.Scalars.columns(scalars=np.asarray(s.values)))
        for path, log in self.logs.items():
            rec.send_columns(path, indexes=_indexes(log.turns, log.times),
                             columns=rr.TextLog.columns(
                                 text=log.text, level=log.levels,
                                 color=np.asarray(log.colors, dtype=np.uint32)))
        self.series.clear()
        self.logs.clear()


def _indexes(turns: Sequence[int], times: Sequence[int]) -> list[rr.TimeColumn]:
    return [rr.TimeColumn(TIMELINE_TURN, sequence=np.asarray(turns, dtype=np.int64)),
            rr.TimeColumn(TIMELINE_TIME, timestamp=_ns(times))]


def _ns(times: Sequence[int]) -> npt.NDArray[np.datetime64]:
    return np.asarray(times, dtype=np.int64).view("datetime64[ns]")


class Immediate:
    """Logs every row at once (live sessions)."""

    def __init__(self, rec: rr.RecordingStream, mode: TextMode = TextMode.native) -> None:
        self.rec = rec
        self.mode = mode
        self._at: tuple[int, int] | None = None

    def _time(self, turn: int, t: int) -> None:
        if self._at != (turn, t):
            self._at = (turn, t)
            self.rec.set_time(TIMELINE_TURN, sequence=turn)
            self.rec.set_time(TIMELINE_TIME, timestamp=np.datetime64(t, "ns"))

    def static(self, path: str, *archetypes: Any) -> None:
        self.rec.log(path, *archetypes, static=True)

    def scalar(self, path: str, turn: int, t: int, value: float) -> None:
        self._time(turn, t)
        self.rec.log(path, rr.Scalars(value))

    def retract(self, points: list[tuple[str, int]]) -> None:
        """Logged rows cannot be taken back; the new reward redraws the turn."""

    def text(self, turn: int, t: int, text: str, level: str, path: str = "/log") -> None:
        self._time(turn, t)
        self.rec.log(path, rr.TextLog(shown_text(text, self.mode), level=level,
                                      color=_level_color(level)))
