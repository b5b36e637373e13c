"""Sessions on a rerun timeline: the only module of dalog that imports rerun.

One rerun recording per session (application id ``dalog``, recording name
``participant · file``), two timelines: ``turn`` (sequence) and ``time`` (the MCAP log
time). A whole file is folded once and sent in columns (:func:`log_session`); a session
being recorded is streamed turn by turn with the same fold (:class:`LiveView`).

Entity paths (``{p}`` a particle, ``{s}`` a state key, ``{a}`` an action)::

    /probabilities/{block}/{s}/{a}   P(a | s) after each reward (Figs. 8-10); the
                                     memory block is under /memory instead
    /splits/{block}/{parent}         a marker at the split turn (y = the probability of
                                     the action that was punished)
    /utterances/{p}/cumulative       Yes-minus-No count of the utterances with {p}
                                     (Fig. 3): blue circle = reward +1, red triangle = -1
    /utterances/{p}/chosen           probability, at decision time, of the action chosen
                                     by the internal block (``process``, else ``motion``)
    /memory/{object}_{word}          stepwise: P(consistent | pair)
    /memory/{object}/{word}          switching: P(word | object)
    /q/{block}/{s}/{a}               Q values of every block (memory included)
    /log                             one TextLog line per turn (INFO), corrections (WARN),
                                     splits (SPLIT), policy changes (POLICY)
    /session                         the session's properties as markdown
    /utterances/origin               an invisible point at (turn 0, 0) that makes every
                                     particle's plots start at turn 0, so columns line up

Blueprint (:func:`blueprint`, one function per view): tab "dashboard" = one column per
particle (Fig. 3 beside p(choice), then one P(action) plot per block), below them the
turn log, memory and the session; tab "probabilities" = the same plots full size with
legends; tab "Q values". Probability axes are fixed to 0..1.

After a split of ``{p}`` in a block, the ``{p}`` series of that block end at the split
turn and ``{p}_yes``/``{p}_no`` begin there. Every action has one colour in every plot;
the ``_yes`` states are drawn with circles, the ``_no`` states with crosses.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import uuid
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, Protocol

import numpy as np
import numpy.typing as npt
import rerun as rr
import rerun.blueprint as rrb

from dalog import events as ev
from dalog.errors import DalogError, OutputExistsError

APPLICATION_ID: Final = "dalog"
TIMELINE_TURN: Final = "turn"
TIMELINE_TIME: Final = "time"

Message = tuple[ev.Event, int]  # (event, MCAP log time in ns)

# ------------------------------------------------------------------------------ styling

Rgb = tuple[int, int, int]

#: One colour per action (and per content word), the same in every plot.
ACTION_COLORS: Final[dict[str, Rgb]] = {
    "nod": (0, 170, 120),
    "shake": (230, 85, 20),
    "none": (150, 150, 150),
    "nee": (220, 120, 190),
    "memorize": (90, 180, 240),
    "recall": (240, 170, 0),
    "consistent": (60, 130, 230),
    "inconsistent": (240, 200, 40),
    "apple": (230, 70, 60),
    "banana": (240, 210, 50),
    "tasty": (180, 120, 230),
}
_PALETTE: Final[tuple[Rgb, ...]] = (
    (86, 180, 233), (0, 158, 115), (240, 228, 66), (0, 114, 178), (213, 94, 0),
    (204, 121, 167), (230, 159, 0), (170, 170, 170),
)
POSITIVE: Final[Rgb] = (60, 140, 255)  # reward +1: blue circle (Fig. 3)
NEGATIVE: Final[Rgb] = (235, 50, 50)  # reward -1: red triangle (Fig. 3)
SPLIT_COLOR: Final[Rgb] = (255, 255, 255)
LEVEL_COLORS: Final[dict[str, Rgb]] = {
    "WARN": (240, 200, 40), "SPLIT": (230, 110, 230), "POLICY": (90, 200, 240)}

#: Blocks shown per particle before a session says otherwise (learner -> blocks).
LEARNER_BLOCKS: Final[dict[str, tuple[str, ...]]] = {
    "switching": ("process", "speech"), "stepwise": ("motion", "speech")}
MEMORY: Final = "memory"
ORIGIN: Final = "/utterances/origin"
_INTERNAL_ORDER: Final[tuple[str, ...]] = ("process", "motion")


def color_of(name: str) -> Rgb:
    """The fixed colour of an action or word (a stable palette entry if unknown)."""
    c = ACTION_COLORS.get(name)
    return c if c is not None else _PALETTE[zlib.crc32(name.encode()) % len(_PALETTE)]


def _rgba(c: Rgb) -> int:
    return (c[0] << 24) | (c[1] << 16) | (c[2] << 8) | 0xFF


# ------------------------------------------------------------------------------ the fold


class Sink(Protocol):
    """Where the fold puts what it derives (columns for files, immediate logs live)."""

    def static(self, path: str, *archetypes: Any) -> None: ...
    def scalar(self, path: str, turn: int, t: int, value: float,
               marker: str | None = None, color: int | None = None) -> None: ...
    def text(self, turn: int, t: int, text: str, level: str) -> None: ...


@dataclass
class Layout:
    """What the blueprint needs to know of a session."""

    particles: list[str] = field(default_factory=list)
    blocks: list[str] = field(default_factory=list)  # per-particle blocks, memory excluded
    internal: list[str] = field(default_factory=list)  # the blocks of /utterances/{p}/chosen
    memory: bool = False
    splits: bool = False  # whether states may split (stepwise), for the plots' key

    def merge(self, other: Layout) -> None:
        for mine, theirs in ((self.particles, other.particles), (self.blocks, other.blocks),
                             (self.internal, other.internal)):
            mine.extend(x for x in theirs if x not in mine)
        self.memory = self.memory or other.memory
        self.splits = self.splits or other.splits


@dataclass
class _Turn:
    turn: int
    object: str | None = None
    text: str = ""
    word: str | None = None
    particle: str | None = None
    label: str | None = None
    decision: ev.Decision | None = None
    corrections: int = 0
    t: int = 0


def _yes_no(label: str | None) -> str:
    return {"yes": "Yes-U", "no": "No-U"}.get(label or "", "?")


#: Characters the viewer's only font (Inter) is known to draw beyond Latin, Greek and
#: Cyrillic; the headless viewer panics on a glyph it lacks (e.g. kana, U+2715).
_SAFE_SYMBOLS: Final = frozenset(
    "\u25cf\u25b2\u25bc\u25c6\u00d7\u2212\u2713\u2717\u2192\u2026\u2248")


def safe_text(text: str) -> str:
    """``text`` with every character the viewer may lack replaced by ``?``."""
    if text.isascii():
        return text
    return "".join(c if ord(c) < 0x530 or 0x2000 <= ord(c) <= 0x206F or c in _SAFE_SYMBOLS
                   else "?" for c in text)


def _utterance_text(text: str, word: str | None = None, particle: str | None = None) -> str:
    """The text as the viewer can draw it: kana or kanji (which its font lacks) become
    the romaji of the parsed (word, particle), marked as such."""
    shown = safe_text(text)
    if shown == text:
        return text
    if word and particle:
        from dalog.errors import DalogError
        from dalog.lexicon import surface

        try:
            return f"{surface(word, particle)} [kana]"
        except (DalogError, KeyError):
            pass
    return "(non-Latin text)"


def _fmt(x: float) -> str:
    return f"{x:.2f}"


def _markdown_table(rows: Iterable[tuple[str, object]]) -> str:
    return "\n".join(f"- **{k}**: {v}" for k, v in rows)


class _Fold:
    """Turns a session's events into series, text lines and static styles.

    Incremental (one event at a time) so that files and live sessions share it.
    """

    def __init__(self, sink: Sink, *, file: str = "") -> None:
        self.sink = sink
        self.file = file
        self.start: ev.SessionStart | None = None
        self.layout = Layout()
        self.cur: _Turn | None = None
        self.cumulative: dict[str, int] = {}
        self.counts: dict[str, list[int]] = {}  # particle -> [yes, no]
        self.turns = 0
        self.split_at: dict[tuple[str, str], int] = {}  # (block, parent) -> split turn
        self.splits: list[ev.StateSplit] = []
        self.policies: list[ev.PolicyChange] = []
        self.end: ev.SessionEnd | None = None
        self.true_pairs: set[tuple[str, str]] = set()
        self._styled: set[str] = set()
        self._q_paths: dict[tuple[str, str, str], tuple[str | None, str]] = {}
        self.last_t = 0

    # ------------------------------------------------------------------ styles
    def _style_once(self, path: str, *archetypes: Any) -> None:
        if path not in self._styled:
            self._styled.add(path)
            self.sink.static(path, *archetypes)

    def _style_state_series(self, path: str, state: str, action: str) -> None:
        c = _rgba(color_of(action))
        suffix = state.rsplit("_", 1)[-1] if "_" in state else ""
        name = f"{action} | {suffix}" if suffix in ("yes", "no") else action
        if suffix == "yes":
            self._style_once(path, rr.SeriesLines(colors=c, names=name, widths=2.0),
                             rr.SeriesPoints(colors=c, names=name, markers="circle",
                                             marker_sizes=2.5))
        elif suffix == "no":
            self._style_once(path, rr.SeriesLines(colors=c, names=name, widths=2.0),
                             rr.SeriesPoints(colors=c, names=name, markers="cross",
                                             marker_sizes=3.0))
        else:
            self._style_once(path, rr.SeriesLines(colors=c, names=name, widths=2.0))

    def _memory_style(self, path: str, obj: str, word: str, name: str) -> None:
        true = (obj, word) in self.true_pairs
        self._style_once(path, rr.SeriesLines(
            colors=_rgba(color_of(word)), names=f"{name} ({'true' if true else 'false'})",
            widths=3.0 if true else 1.2))

    # ------------------------------------------------------------------ events
    def feed(self, e: ev.Event, t: int) -> None:
        self.last_t = t
        if isinstance(e, ev.QSnapshot):
            self._snapshot(e, t)
        elif isinstance(e, ev.Perception):
            self._close_open_turn()
            self.cur = _Turn(turn=e.turn, object=e.object, t=t)
        elif isinstance(e, ev.Utterance):
            cur = self._turn(e.turn, t)
            cur.text, cur.word, cur.particle, cur.label = e.text, e.word, e.particle, e.label
        elif isinstance(e, ev.Decision):
            self._turn(e.turn, t).decision = e
        elif isinstance(e, ev.Reward):
            self._reward(e, t)
        elif isinstance(e, ev.Correction):
            self._correction(e, t)
        elif isinstance(e, ev.StateSplit):
            self._split(e, t)
        elif isinstance(e, ev.PolicyChange):
            self.policies.append(e)
            self.sink.text(e.turn, t, f"#{e.turn} policy {e.policy}: {e.old} -> {e.new}"
                           + (f" ({e.reason})" if e.reason else ""), "POLICY")
        elif isinstance(e, ev.SessionStart):
            self._session_start(e, t)
        elif isinstance(e, ev.SessionEnd):
            self._close_open_turn()
            self.end = e
            self.sink.text(e.turn, t, f"#{e.turn} session end: {e.reason} after {e.turns} "
                           "turns", "INFO")
            self._document()

    def finish(self) -> None:
        """End of the stream: an unrewarded last turn is logged, the document completed."""
        self._close_open_turn()
        self._document()

    def _turn(self, turn: int, t: int) -> _Turn:
        if self.cur is None or self.cur.turn != turn:
            self._close_open_turn()
            self.cur = _Turn(turn=turn, t=t)
        return self.cur

    def _session_start(self, e: ev.SessionStart, t: int) -> None:
        self.start = e
        self.true_pairs = {(p.object, p.word) for p in e.world.true_pairs}
        lay = Layout(particles=list(e.world.particles),
                     blocks=list(LEARNER_BLOCKS.get(e.learner, ())))
        lay.internal = [b for b in _INTERNAL_ORDER if b in lay.blocks][:1]
        lay.memory = e.learner in LEARNER_BLOCKS
        lay.splits = e.learner == "stepwise"
        self.layout.merge(lay)
        teacher = e.metadata.get("teacher")
        self.sink.text(0, t, f"session start: {e.participant} · {e.learner} · seed {e.seed}"
                       + (f" · simulated teacher {_teacher_name(teacher)}" if teacher else ""),
                       "INFO")
        # An invisible point at (0, 0) in every particle's plots, so that their turn axes
        # all begin at 0 (Fig. 3 starts there) and the columns line up.
        self._style_once(ORIGIN, rr.SeriesPoints(colors=0, marker_sizes=0.1, names="origin"))
        self.sink.scalar(ORIGIN, 0, t, 0.0)
        self._document()

    def _correction(self, e: ev.Correction, t: int) -> None:
        cur = self._turn(e.turn, t)
        cur.corrections += 1
        if e.target == "perception":
            what = f"object {cur.object} -> {e.object}"
            cur.object = e.object
        else:
            what = (f"utterance \u201c{_utterance_text(cur.text, cur.word, cur.particle)}"
                    f"\u201d -> \u201c{_utterance_text(e.text or '', e.word, e.particle)}\u201d "
                    f"({e.word}, {e.particle})")
            cur.text = e.text or cur.text
            cur.word = e.word or cur.word
            cur.particle = e.particle or cur.particle
        if e.label is not None:
            cur.label = e.label
        self.sink.text(e.turn, t, f"#{e.turn} correction of the {what}"
                       + (f": {e.reason}" if e.reason else ""), "WARN")

    def _split(self, e: ev.StateSplit, t: int) -> None:
        self.splits.append(e)
        self.layout.splits = True
        self.split_at[(e.block, e.parent)] = e.turn
        path = f"/splits/{e.block}/{e.parent}"
        self._style_once(path, rr.SeriesPoints(colors=_rgba(SPLIT_COLOR), markers="diamond",
                                               marker_sizes=6.0, names="split"))
        self.sink.scalar(path, e.turn, t, e.probability)
        self.sink.text(e.turn, t, f"#{e.turn} split: {e.block} state '{e.parent}' -> "
                       f"{', '.join(e.children)} ({e.action} had p={_fmt(e.probability)} "
                       "and was punished)", "SPLIT")

    def _reward(self, e: ev.Reward, t: int) -> None:
        cur = self.cur
        if cur is None or cur.turn != e.judged_turn:
            self.sink.text(e.turn, t, f"#{e.turn} reward {e.value:+d} for turn {e.judged_turn} "
                           "(no turn open)", "WARN")
            return
        self.cur = None
        self.turns = max(self.turns, cur.turn)
        p = cur.particle
        if p is not None and cur.label in ("yes", "no"):
            if p not in self.layout.particles:
                self.layout.particles.append(p)
            yes = cur.label == "yes"
            self.cumulative[p] = self.cumulative.get(p, 0) + (1 if yes else -1)
            self.counts.setdefault(p, [0, 0])[0 if yes else 1] += 1
            path = f"/utterances/{p}/cumulative"
            self._style_once(path, rr.SeriesPoints(names=f"Yes\u2212No ({p})",
                                                   marker_sizes=3.0))
            pos = e.value > 0
            self.sink.scalar(path, cur.turn, t, float(self.cumulative[p]),
                             marker="circle" if pos else "up",
                             color=_rgba(POSITIVE if pos else NEGATIVE))
            d = cur.decision
            if d is not None:
                block = next((b for b in _INTERNAL_ORDER if b in d.blocks), None)
                if block is not None:
                    if block not in self.layout.internal:
                        self.layout.internal.append(block)
                    choice = d.blocks[block]
                    cpath = f"/utterances/{p}/chosen"
                    self._style_once(cpath, rr.SeriesPoints(
                        names=f"P(chosen {block} action)", markers="circle",
                        marker_sizes=2.5))
                    self.sink.scalar(cpath, cur.turn, t,
                                     choice.probabilities.get(choice.action, 0.0),
                                     color=_rgba(color_of(choice.action)))
        self.sink.text(cur.turn, t, self._turn_line(cur, e.value), "INFO")

    def _close_open_turn(self) -> None:
        cur, self.cur = self.cur, None
        if cur is not None and (cur.decision is not None or cur.text):
            self.sink.text(cur.turn, self.last_t, self._turn_line(cur, None), "WARN")

    def _turn_line(self, cur: _Turn, reward: int | None) -> str:
        parts = [f"#{cur.turn} {cur.object or '?'} shown"]
        if cur.text:
            said = _utterance_text(cur.text, cur.word, cur.particle)
            parts.append(f"\u201c{said}\u201d ({cur.word}, {cur.particle}; "
                         f"{_yes_no(cur.label)})")
        d = cur.decision
        if d is None:
            parts.append("no decision")
        else:
            if d.belief is not None:
                parts.append(f"belief {d.belief}")
            if "process" in d.blocks:
                s = _choice(d.blocks["process"])
                if d.recall_probability is not None:
                    s += (f", P({d.word}|{d.object})={_fmt(d.recall_probability)} "
                          + ("verified" if d.verified else "not verified"))
                parts.append(s)
            resp = []
            for block, action in (("motion", d.motion), ("speech", d.speech)):
                c = d.blocks.get(block)
                resp.append(action if c is None else
                            f"{action} ({_fmt(c.probabilities.get(c.action, 0.0))})")
            states = {c.state for b, c in d.blocks.items() if b != MEMORY} - {d.particle}
            parts.append("-> " + " + ".join(resp)
                         + (f" [{', '.join(sorted(states))}]" if states else ""))
        parts.append(f"reward {reward:+d}" if reward is not None else "no reward")
        if cur.corrections:
            parts.append(f"after {cur.corrections} correction"
                         + ("s" if cur.corrections > 1 else ""))
        return " · ".join(parts)

    def _snapshot(self, e: ev.QSnapshot, t: int) -> None:
        block, turn, sink, paths = e.block, e.turn, self.sink, self._q_paths
        if block == MEMORY:
            self.layout.memory = True
        elif block not in self.layout.blocks:
            self.layout.blocks.append(block)
        for state, actions in e.states.items():
            split = self.split_at.get((block, state))
            if split is not None and split < turn:
                continue  # the parent's series ends at the split turn
            for action, av in actions.items():
                key = (block, state, action)
                pp = paths.get(key)
                if pp is None:
                    pp = self._new_paths(block, state, action, tuple(actions))
                    paths[key] = pp
                ppath, qpath = pp
                if ppath is not None:
                    sink.scalar(ppath, turn, t, av.p)
                sink.scalar(qpath, turn, t, av.q)

    def _new_paths(self, block: str, state: str, action: str,
                   actions: tuple[str, ...]) -> tuple[str | None, str]:
        qpath = f"/q/{block}/{state}/{action}"
        self._style_state_series(qpath, state, action)
        ppath: str | None
        if block != MEMORY:
            ppath = f"/probabilities/{block}/{state}/{action}"
            self._style_state_series(ppath, state, action)
        elif set(actions) == {"consistent", "inconsistent"}:
            # stepwise: one series per (object, word) pair, P(consistent)
            ppath = f"/memory/{state}" if action == "consistent" else None
            if ppath is not None:
                obj, _, word = state.partition("_")
                self._memory_style(ppath, obj, word, f"{obj} ~ {word}")
        else:
            # switching: P(word | object)
            ppath = f"/memory/{state}/{action}"
            self._memory_style(ppath, state, action, f"P({action} | {state})")
        return ppath, qpath

    def _document(self) -> None:
        e = self.start
        if e is None:
            return
        teacher = e.metadata.get("teacher")
        head = [("participant", e.participant), ("file", self.file or "-"),
                ("learner", e.learner), ("seed", e.seed),
                ("teacher", f"{_teacher_name(teacher)} (simulated)" if teacher
                 else "human")]
        head += [(k, v) for k, v in (("experiment", e.experiment), ("operator", e.operator),
                                     ("lexicon", e.lexicon)) if v]
        head += [("dalog", e.dalog_version), ("schema", e.schema_version)]
        md = [f"## {e.participant} · {e.learner}", _markdown_table(head),
              "### Parameters", _markdown_table(sorted(e.params.items()))]
        other = {k: v for k, v in e.metadata.items() if k != "teacher"}
        if isinstance(teacher, Mapping):
            other.update({f"teacher.{k}": v for k, v in teacher.items()})
        if other:
            md += ["### Metadata", _markdown_table(sorted(other.items()))]
        w = e.world
        md += ["### World", _markdown_table([
            ("name", w.name), ("objects", ", ".join(w.objects)),
            ("words", ", ".join(w.words)), ("particles", ", ".join(w.particles)),
            ("true pairs", ", ".join(f"{p.object} ~ {p.word}" for p in w.true_pairs))])]
        summary: list[tuple[str, object]] = [("turns", self.turns)]
        summary += [(f"{p}: Yes-U / No-U", f"{c[0]} / {c[1]}") for p, c in self.counts.items()]
        summary += [(f"split #{s.turn}", f"{s.block} '{s.parent}' ({s.action} "
                     f"p={_fmt(s.probability)})") for s in self.splits]
        summary += [(f"policy #{p.turn}", f"{p.policy}: {p.old} -> {p.new}")
                    for p in self.policies]
        if self.end is not None:
            summary.append(("end", f"{self.end.reason} ({self.end.turns} turns)"))
        md += ["### So far" if self.end is None else "### Summary", _markdown_table(summary)]
        self.sink.static("/session", rr.TextDocument(safe_text("\n\n".join(md)),
                                                      media_type=rr.MediaType.MARKDOWN))


def _choice(c: ev.BlockChoice) -> str:
    return f"{c.action} ({_fmt(c.probabilities.get(c.action, 0.0))})"


def _teacher_name(teacher: object) -> str:
    if isinstance(teacher, Mapping):
        for k in ("persona", "name", "teacher"):
            if k in teacher:
                return str(teacher[k])
    return str(teacher)


# ------------------------------------------------------------------------------ sinks


@dataclass
class _Series:
    turns: list[int] = field(default_factory=list)
    times: list[int] = field(default_factory=list)
    values: list[float] = field(default_factory=list)
    markers: list[str] = field(default_factory=list)
    colors: list[int] = field(default_factory=list)


class _Columns:
    """Accumulates every series of a file, then sends each with one ``send_columns``."""

    def __init__(self, rec: rr.RecordingStream) -> None:
        self.rec = rec
        self.series: dict[str, _Series] = {}
        self.log: _Series = _Series()
        self.log_text: list[str] = []
        self.log_levels: list[str] = []

    def static(self, path: str, *archetypes: Any) -> None:
        self.rec.log(path, *archetypes, static=True)

    def scalar(self, path: str, turn: int, t: int, value: float,
               marker: str | None = None, color: int | None = None) -> None:
        s = self.series.get(path)
        if s is None:
            s = self.series[path] = _Series()
        s.turns.append(turn)
        s.times.append(t)
        s.values.append(value)
        if marker is not None:
            s.markers.append(marker)
        if color is not None:
            s.colors.append(color)

    def text(self, turn: int, t: int, text: str, level: str) -> None:
        self.log.turns.append(turn)
        self.log.times.append(t)
        self.log_text.append(safe_text(text))
        self.log_levels.append(level)
        self.log.colors.append(_rgba(LEVEL_COLORS.get(level, (210, 210, 210))))

    def send(self) -> None:
        rec = self.rec
        for path, s in self.series.items():
            cols: list[Any] = list(rr.Scalars.columns(scalars=np.asarray(s.values)))
            if s.markers or s.colors:
                cols += list(rr.SeriesPoints.columns(
                    markers=[_MARKERS[m] for m in s.markers] or None,
                    colors=np.asarray(s.colors, dtype=np.uint32) if s.colors else None))
            rec.send_columns(path, indexes=_indexes(s), columns=cols)
        if self.log_text:
            rec.send_columns("/log", indexes=_indexes(self.log), columns=rr.TextLog.columns(
                text=self.log_text, level=self.log_levels,
                color=np.asarray(self.log.colors, dtype=np.uint32)))


_MARKERS: Final = {m.name.lower(): m for m in rr.components.MarkerShape}


def _indexes(s: _Series) -> list[rr.TimeColumn]:
    return [rr.TimeColumn(TIMELINE_TURN, sequence=np.asarray(s.turns, dtype=np.int64)),
            rr.TimeColumn(TIMELINE_TIME, timestamp=_ns(s.times))]


def _ns(times: Sequence[int]) -> npt.NDArray[np.datetime64]:
    return np.asarray(times, dtype=np.int64).view("datetime64[ns]")


class _Immediate:
    """Logs every row at once (live sessions)."""

    def __init__(self, rec: rr.RecordingStream) -> None:
        self.rec = rec
        self._at: tuple[int, int] | None = None

    def _time(self, turn: int, t: int) -> None:
        if self._at != (turn, t):
            self._at = (turn, t)
            self.rec.set_time(TIMELINE_TURN, sequence=turn)
            self.rec.set_time(TIMELINE_TIME, timestamp=np.datetime64(t, "ns"))

    def static(self, path: str, *archetypes: Any) -> None:
        self.rec.log(path, *archetypes, static=True)

    def scalar(self, path: str, turn: int, t: int, value: float,
               marker: str | None = None, color: int | None = None) -> None:
        self._time(turn, t)
        if marker is None and color is None:
            self.rec.log(path, rr.Scalars(value))
        else:
            self.rec.log(path, rr.Scalars(value), rr.SeriesPoints(
                markers=None if marker is None else [_MARKERS[marker]],
                colors=None if color is None else [color]))

    def text(self, turn: int, t: int, text: str, level: str) -> None:
        self._time(turn, t)
        self.rec.log("/log", rr.TextLog(safe_text(text), level=level,
                                        color=_rgba(LEVEL_COLORS.get(level, (210, 210, 210)))))


# ------------------------------------------------------------------------------ recordings


def new_recording(name: str, *, recording_id: str | None = None) -> rr.RecordingStream:
    """A recording stream of application ``dalog`` (no sink yet: add one before logging)."""
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id or uuid.uuid4().hex,
                             send_properties=True)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    rec.send_recording_name(name)
    return rec


def recording_name(start: ev.SessionStart | None, file: str) -> str:
    """``participant · file`` (either alone when the other is unknown)."""
    parts = [p for p in ((start.participant if start else ""), file) if p]
    return safe_text(" · ".join(parts)) or "dalog session"


def _properties(rec: rr.RecordingStream, start: ev.SessionStart, file: str) -> None:
    teacher = start.metadata.get("teacher")
    session: dict[str, Any] = {k: safe_text(v) for k, v in {
        "participant": start.participant, "learner": start.learner, "seed": str(start.seed),
        "file": file, "teacher": _teacher_name(teacher) if teacher else "human",
        "experiment": start.experiment, "operator": start.operator}.items()}
    rec.send_property("session", rr.AnyValues(**session))
    params: dict[str, Any] = {k: safe_text(v) if isinstance(v, str) else v
                              for k, v in start.params.items()}
    if params:
        rec.send_property("params", rr.AnyValues(**params))


def log_session(rec: rr.RecordingStream, messages: Iterable[Message], *,
                file: str = "") -> Layout:
    """Fold a whole session into ``rec`` in columns; returns its layout for the blueprint.

    Pure apart from what is sent to ``rec`` (whose sink the caller chose).
    """
    sink = _Columns(rec)
    fold = _Fold(sink, file=file)
    first = True
    for e, t in messages:
        if first:
            first = False
            rec.send_recording_start_time_nanos(t)
        if isinstance(e, ev.SessionStart):
            rec.send_recording_name(recording_name(e, file))
            _properties(rec, e, file)
        fold.feed(e, t)
    fold.finish()
    sink.send()
    return fold.layout


def layout_of(messages: Iterable[Message]) -> Layout:
    """The layout of a session without logging it (particles, blocks, memory)."""
    lay = Layout()
    for e, _ in messages:
        if isinstance(e, ev.SessionStart):
            lay.merge(Layout(particles=list(e.world.particles),
                             blocks=list(LEARNER_BLOCKS.get(e.learner, ())),
                             internal=[b for b in _INTERNAL_ORDER
                                       if b in LEARNER_BLOCKS.get(e.learner, ())][:1],
                             memory=e.learner in LEARNER_BLOCKS,
                             splits=e.learner == "stepwise"))
        elif isinstance(e, ev.QSnapshot):
            if e.block == MEMORY:
                lay.memory = True
            elif e.block not in lay.blocks:
                lay.blocks.append(e.block)
        elif isinstance(e, ev.StateSplit):
            lay.splits = True
        elif isinstance(e, ev.Decision) and not lay.internal:
            lay.internal = [b for b in _INTERNAL_ORDER if b in e.blocks][:1]
    return lay


# ------------------------------------------------------------------------------ blueprint

_PROB_AXIS: Final = (0.0, 1.0)


def utterance_view(particle: str) -> rrb.TimeSeriesView:
    """Fig. 3: the cumulative Yes-minus-No count of the utterances with ``particle``."""
    return rrb.TimeSeriesView(
        name=f"{particle}: Yes\u2212No (\u25cf +1, \u25b2 \u22121)",
        origin=f"/utterances/{particle}",
        contents=[f"/utterances/{particle}/cumulative", ORIGIN],
        plot_legend=rrb.PlotLegend(visible=False))


def chosen_view(particle: str, internal: Sequence[str]) -> rrb.TimeSeriesView:
    """Probability of the internal block's chosen action for ``particle``, per utterance.

    ``internal`` (e.g. ``process``) only documents which block that is.
    """
    del internal
    return rrb.TimeSeriesView(
        name=f"{particle}: p(choice)", origin=f"/utterances/{particle}",
        contents=[f"/utterances/{particle}/chosen", ORIGIN],
        axis_y=rrb.ScalarAxis(range=_PROB_AXIS, zoom_lock=True),
        plot_legend=rrb.PlotLegend(visible=False))


def _state_contents(root: str, block: str, particle: str) -> list[str]:
    return [f"{root}/{block}/{particle}{suffix}/**" for suffix in ("", "_yes", "_no")]


def probability_view(block: str, particle: str, *, legend: bool = False,
                     splits: bool = True) -> rrb.TimeSeriesView:
    """Figs. 8-10: P(action | state) of ``block`` for ``particle`` and its split states."""
    key = " (\u25cf yes, \u00d7 no, \u25c6 split)" if splits else ""
    return rrb.TimeSeriesView(
        name=f"{particle}: {block} P(action){key}",
        origin="/",
        contents=[*_state_contents("/probabilities", block, particle),
                  f"/splits/{block}/{particle}", *([] if legend else [ORIGIN])],
        axis_y=rrb.ScalarAxis(range=_PROB_AXIS, zoom_lock=True),
        plot_legend=rrb.PlotLegend(corner="RightBottom", visible=legend))


def q_view(block: str, particle: str) -> rrb.TimeSeriesView:
    """Q values of ``block`` for ``particle`` and its split states."""
    return rrb.TimeSeriesView(
        name=f"{particle}: {block} Q", origin="/",
        contents=_state_contents("/q", block, particle),
        axis_y=rrb.ScalarAxis(range=(-1.0, 1.0)),
        plot_legend=rrb.PlotLegend(corner="RightBottom", visible=True))


def memory_view(what: str = "P(consistent | object ~ word) / P(word | object)"
                ) -> rrb.TimeSeriesView:
    """P(consistent | object, word) (stepwise) or P(word | object) (switching)."""
    return rrb.TimeSeriesView(
        name=f"memory: {what}", origin="/",
        contents=["/memory/**"],
        axis_y=rrb.ScalarAxis(range=_PROB_AXIS, zoom_lock=True),
        plot_legend=rrb.PlotLegend(corner="RightBottom", visible=True))


def memory_q_view() -> rrb.TimeSeriesView:
    """Q values of the memory block."""
    return rrb.TimeSeriesView(name="memory: Q", origin="/q/memory",
                              plot_legend=rrb.PlotLegend(corner="RightBottom", visible=True))


def log_view() -> rrb.TextLogView:
    """Every turn, correction, split and policy change."""
    return rrb.TextLogView(
        name="turns (INFO), corrections (WARN), splits (SPLIT), policy changes (POLICY)",
        origin="/log",
        columns=rrb.TextLogColumns(timeline_columns=[], text_log_columns=["LogLevel", "Body"]))


def session_view() -> rrb.TextDocumentView:
    """Participant, learner, parameters, seed, teacher, world, summary."""
    return rrb.TextDocumentView(name="session", origin="/session")


def particle_column(particle: str, layout: Layout) -> rrb.Vertical:
    """One particle: Fig. 3 beside its chosen-action probability, then one plot per block."""
    return rrb.Vertical(
        rrb.Horizontal(utterance_view(particle), chosen_view(particle, layout.internal),
                       column_shares=[1.3, 1.0]),
        *(probability_view(b, particle, splits=layout.splits) for b in layout.blocks),
        name=particle)


def _merged(layouts: Sequence[Layout]) -> Layout:
    lay = Layout()
    for one in layouts:
        lay.merge(one)
    if not lay.particles:
        lay.particles = ["yo", "ne", "ka"]
    return lay


def _memory_what(lay: Layout) -> str:
    if lay.splits and "process" not in lay.blocks:
        return "P(consistent | object ~ word)"
    if not lay.splits:
        return "P(word | object)"
    return "P(consistent | object ~ word) / P(word | object)"


def dashboard(lay: Layout) -> rrb.Vertical:
    """The particles side by side; the turn log, memory and session below."""
    bottom: list[Any] = [log_view()]
    shares: list[float] = [4.0]
    if lay.memory:
        bottom.append(memory_view(_memory_what(lay)))
        shares.append(2.0)
    bottom.append(session_view())
    shares.append(1.3)
    return rrb.Vertical(
        rrb.Horizontal(*(particle_column(p, lay) for p in lay.particles)),
        rrb.Horizontal(*bottom, column_shares=shares),
        row_shares=[3.0, 1.3], name="dashboard")


def figures(lay: Layout) -> rrb.Grid:
    """Figs. 8-10 at full size with legends: one plot per block and particle."""
    return rrb.Grid(*(probability_view(b, p, legend=True, splits=lay.splits)
                      for b in lay.blocks for p in lay.particles),
                    *([memory_view(_memory_what(lay))] if lay.memory else []),
                    grid_columns=len(lay.particles), name="probabilities")


def q_values(lay: Layout) -> rrb.Grid:
    """Q values per block and state."""
    return rrb.Grid(*(q_view(b, p) for b in lay.blocks for p in lay.particles),
                    *([memory_q_view()] if lay.memory else []),
                    grid_columns=len(lay.particles), name="Q values")


def blueprint(layouts: Sequence[Layout]) -> rrb.Blueprint:
    """Tabs: the dashboard, the probability figures with legends, the Q values."""
    lay = _merged(layouts)
    return rrb.Blueprint(
        rrb.Tabs(dashboard(lay), figures(lay), q_values(lay), active_tab=0),
        rrb.BlueprintPanel(state="expanded" if len(layouts) > 1 else "collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE_TURN, play_state="following"),
    )


# ------------------------------------------------------------------------------ files


@dataclass(frozen=True)
class SessionInput:
    """One session to show: its name (the file) and its messages."""

    file: str
    messages: Sequence[Message]


def read_session(path: str | Path) -> SessionInput:
    """A recording's messages (``dalog.mcap``); DalogError on a bad file."""
    from dalog.mcap import open_recording

    p = Path(path)
    if not p.is_file():
        raise DalogError(f"{p}: no such file")
    msgs = [(m.event, m.log_time_ns) for m in open_recording(p).messages()]
    if not msgs:
        raise DalogError(f"{p}: no events to show")
    return SessionInput(p.name, msgs)


def save(sessions: Sequence[SessionInput], out: str | Path, *, overwrite: bool = False,
         inputs: Sequence[str | Path] = ()) -> Path:
    """Write one .rrd holding every session and the dashboard blueprint.

    Written to a temporary file beside ``out`` and renamed, so that a failure leaves no
    half-written file. Several sessions are merged with ``rerun rrd merge``.
    """
    out = Path(out)
    if not sessions:
        raise DalogError("nothing to save: no sessions")
    if any(Path(i).resolve() == out.resolve() for i in inputs):
        raise OutputExistsError(f"{out}: is one of the inputs")
    if out.exists() and not overwrite:
        raise OutputExistsError(f"{out}: exists (use --force to overwrite it)")
    if out.suffix != ".rrd":
        raise DalogError(f"{out}: the output must be an .rrd file")
    bp = blueprint([layout_of(s.messages) for s in sessions])
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".dalog-view-", dir=out.parent) as tmp:
        parts = []
        for i, s in enumerate(sessions):
            part = Path(tmp) / f"{i}.rrd"
            rec = new_recording(s.file)
            rec.save(part, default_blueprint=bp if i == 0 else None)
            log_session(rec, s.messages, file=s.file)
            rec.flush()
            rec.disconnect()
            parts.append(part)
        if len(parts) == 1:
            result = parts[0]
        else:
            result = Path(tmp) / "merged.rrd"
            _rerun_cli("rrd", "merge", *map(str, parts), "-o", str(result))
        os.replace(result, out)
    return out


def _rerun_cli(*args: str) -> None:
    env = {**os.environ, "CI": os.environ.get("CI", "1")}
    proc = subprocess.run([sys.executable, "-m", "rerun", *args], capture_output=True,
                          text=True, env=env, check=False)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["failed"])[-1]
        raise DalogError(f"rerun {' '.join(args[:2])}: {last}")


@dataclass
class Served:
    """Sessions being served: keep it alive as long as the server must run."""

    url: str
    recordings: list[rr.RecordingStream]
    web_url: str | None = None

    @property
    def open_command(self) -> str:
        return f"rerun {self.url}"


def serve(sessions: Sequence[SessionInput], *, grpc_port: int | None = None,
          web: bool = False, web_port: int | None = None) -> Served:
    """Serve the sessions over gRPC (and the web viewer with ``web``); returns at once."""
    bp = blueprint([layout_of(s.messages) for s in sessions])
    recs: list[rr.RecordingStream] = []
    url = ""
    for s in sessions:
        rec = new_recording(s.file)
        if not recs:
            url = rec.serve_grpc(grpc_port=grpc_port, default_blueprint=bp)
        else:
            rec.connect_grpc(url, default_blueprint=bp)
        log_session(rec, s.messages, file=s.file)
        rec.flush()
        recs.append(rec)
    served = Served(url=url, recordings=recs)
    if web:
        served.web_url = serve_web(url, web_port=web_port)
    return served


def serve_web(url: str, *, web_port: int | None = None) -> str:
    """Host the web viewer on localhost, connected to ``url``; returns its address."""
    from urllib.parse import quote

    port = web_port or 9090
    rr.serve_web_viewer(web_port=port, open_browser=False, connect_to=url)
    return f"http://localhost:{port}/?url={quote(url, safe='')}"


def has_display() -> bool:
    """Whether a native viewer could open a window here."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def spawn(sessions: Sequence[SessionInput], *, port: int = 9876) -> None:
    """Open the native viewer (needs a display) and send it the sessions; returns once sent.

    The viewer is the ``rerun`` beside this Python (the venv's) when there is one, else the
    one on PATH; an already running viewer on ``port`` is reused.
    """
    bp = blueprint([layout_of(s.messages) for s in sessions])
    beside = Path(sys.executable).with_name("rerun")
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    for i, s in enumerate(sessions):
        rec = new_recording(s.file)
        if i == 0:
            rr.spawn(port=port, default_blueprint=bp, recording=rec,
                     executable_path=str(beside) if beside.is_file() else None)
        else:
            rec.connect_grpc(url, default_blueprint=bp)
        log_session(rec, s.messages, file=s.file)
        rec.flush()


# ------------------------------------------------------------------------------ live


class LiveView:
    """The dashboard of a session being recorded, updated on every event.

    >>> live = LiveView.serve(start)            # doctest: +SKIP
    >>> session.add_listener(live.on_event)     # doctest: +SKIP
    >>> print(live.open_command)                # doctest: +SKIP

    ``LiveView(rec)`` streams into any recording stream (a file, a viewer, a server).
    """

    def __init__(self, rec: rr.RecordingStream, *, file: str = "",
                 start: ev.SessionStart | None = None, start_time_ns: int | None = None
                 ) -> None:
        self.rec = rec
        self.file = file
        self.url: str | None = None
        self.web_url: str | None = None
        self._fold = _Fold(_Immediate(rec), file=file)
        self._sent: tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...], bool] | None = None
        self._started = False
        if start is not None:
            self.on_event(start, start_time_ns if start_time_ns is not None else 0)

    @classmethod
    def serve(cls, start: ev.SessionStart | None = None, *, file: str = "",
              grpc_port: int | None = None, web: bool = False, web_port: int | None = None,
              start_time_ns: int | None = None) -> LiveView:
        """Serve the live view over gRPC (``web``: also the web viewer); returns at once."""
        rec = new_recording(recording_name(start, file))
        url = rec.serve_grpc(grpc_port=grpc_port)
        view = cls(rec, file=file)
        view.url = url
        if web:
            view.web_url = serve_web(url, web_port=web_port)
        if start is not None:
            import time

            view.on_event(start, start_time_ns if start_time_ns is not None
                          else time.time_ns())
        return view

    @classmethod
    def connect(cls, start: ev.SessionStart | None = None, *, file: str = "",
                url: str = "rerun+http://127.0.0.1:9876/proxy",
                start_time_ns: int | None = None) -> LiveView:
        """Stream the live view into a viewer (or server) already running at ``url``."""
        rec = new_recording(recording_name(start, file))
        rec.connect_grpc(url)
        view = cls(rec, file=file)
        if start is not None:
            import time

            view.on_event(start, start_time_ns if start_time_ns is not None
                          else time.time_ns())
        return view

    @property
    def open_command(self) -> str:
        """The shell command that opens a native viewer on this live view."""
        if self.web_url:
            return f"rerun {self.url}  (or open {self.web_url})"
        return f"rerun {self.url}" if self.url else "(not served)"

    def on_event(self, event: ev.Event, log_time_ns: int) -> None:
        """Show one event (in write order) with its log time."""
        if isinstance(event, ev.SessionStart):
            if self._started and self._fold.start == event:
                return  # the start given to the constructor, seen again from the listener
            self._started = True
            self.rec.send_recording_start_time_nanos(log_time_ns)
            self.rec.send_recording_name(recording_name(event, self.file))
            _properties(self.rec, event, self.file)
        self._fold.feed(event, log_time_ns)
        self._maybe_send_blueprint()

    def _maybe_send_blueprint(self) -> None:
        lay = self._fold.layout
        key = (tuple(lay.particles), tuple(lay.blocks), tuple(lay.internal), lay.memory)
        if key != self._sent and lay.particles:
            self._sent = key
            self.rec.send_blueprint(blueprint([lay]))

    def close(self) -> None:
        """Flush what is pending (a server keeps serving while this object lives)."""
        self._fold.finish()
        self.rec.flush()
