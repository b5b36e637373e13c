"""Where a :class:`~dalog.view._fold.Fold` writes: whole files in columns, live sessions
row by row. Both give a recording the same data (a test compares them).

A file is sent in blocks of turns (:class:`Columns`): what was folded since the last
block is sent with one ``send_columns`` per entity once a turn begins and the block
holds :data:`BLOCK_TURNS` turns or :data:`BLOCK_POINTS` scalar points, then the SDK is
flushed (rerun queues what is sent without bound until it is written: 20 blocks of 2
million scalars sent to ``rr.save`` unflushed grew the process to 617 MB, flushed after
each block it stayed at 180-214 MB). So a view of any length holds one block at a time;
every point is kept (a block changes how the .rrd is chunked, not what a viewer shows:
``tests/view/test_view_blocks.py``).
"""

from __future__ import annotations

from array import array
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
import numpy.typing as npt
import rerun as rr

from dalog.view.style import DEFAULT_TEXT, LEVEL_COLORS, TextMode, rgba, shown_text

TIMELINE_TURN: Final = "turn"
TIMELINE_TIME: Final = "time"
#: A block of a file's view: at most this many turns ...
BLOCK_TURNS: Final = 50_000
#: ... or this many scalar points (24 B each while held), whichever comes first.
BLOCK_POINTS: Final = 250_000


@dataclass
class _Series:  # machine arrays: 8 B a number (a list of Python numbers: ~40 B)
    turns: array[int] = field(default_factory=lambda: array("q"))
    times: array[int] = field(default_factory=lambda: array("q"))
    values: array[float] = field(default_factory=lambda: array("d"))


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
    """Accumulates the series of a block of turns, then sends each with one
    ``send_columns`` (:meth:`send`; :meth:`full`: whether a block is complete)."""

    def __init__(self, rec: rr.RecordingStream, mode: TextMode = TextMode.native, *,
                 block_turns: int | None = None, block_points: int | None = None) -> None:
        self.rec = rec
        self.mode = mode
        self.series: dict[str, _Series] = {}
        self.logs: dict[str, _Log] = {}
        self.block_turns = BLOCK_TURNS if block_turns is None else block_turns
        self.block_points = BLOCK_POINTS if block_points is None else block_points
        self.points = 0  # scalar points held
        self._first_turn: int | None = None  # the first turn of the block held
        self._last_turn = 0

    def full(self) -> bool:
        """Whether the block held has reached BLOCK_TURNS turns or BLOCK_POINTS points."""
        return self.points >= self.block_points or (
            self._first_turn is not None
            and self._last_turn - self._first_turn + 1 >= self.block_turns)

    def _at(self, turn: int) -> None:
        if self._first_turn is None:
            self._first_turn = turn
        self._last_turn = max(self._last_turn, turn)

    def static(self, path: str, *archetypes: Any) -> None:
        self.rec.log(path, *archetypes, static=True)

    def scalar(self, path: str, turn: int, t: int, value: float) -> None:
        s = self.series.get(path)
        if s is None:
            s = self.series[path] = _Series()
        s.turns.append(turn)
        s.times.append(t)
        s.values.append(value)
        self.points += 1
        self._at(turn)

    def text(self, turn: int, t: int, text: str, level: str, path: str = "/log") -> None:
        log = self.logs.get(path)
        if log is None:
            log = self.logs[path] = _Log()
        log.turns.append(turn)
        log.times.append(t)
        log.text.append(shown_text(text, self.mode))
        log.levels.append(level)
        log.colors.append(_level_color(level))
        self._at(turn)

    def retract(self, points: list[tuple[str, int]]) -> None:
        """Take back the last point of each (path, turn) (an undone reward's)."""
        for path, turn in reversed(points):
            s = self.series.get(path)
            if s is not None and s.turns and s.turns[-1] == turn:
                s.turns.pop()
                s.times.pop()
                s.values.pop()
                self.points -= 1

    def send(self) -> None:
        """Send every series and log accumulated so far, forget them, and wait until the
        SDK has passed them on (its queue is unbounded)."""
        rec = self.rec
        for path, s in self.series.items():
            rec.send_columns(path, indexes=_indexes(s.turns, s.times),
                             columns=rr.Scalars.columns(
                                 scalars=np.frombuffer(s.values, dtype=np.float64)))
        for path, log in self.logs.items():
            rec.send_columns(path, indexes=_indexes(log.turns, log.times),
                             columns=rr.TextLog.columns(
                                 text=log.text, level=log.levels,
                                 color=np.asarray(log.colors, dtype=np.uint32)))
        sent = bool(self.series or self.logs)
        self.series.clear()
        self.logs.clear()
        self.points = 0
        self._first_turn = None
        if sent:
            rec.flush()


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
