"""A session's events folded into series, text lines and styles (:class:`Fold`).

Incremental (one event at a time) so that files (sent in columns) and live sessions
(logged row by row) share it; it writes through a :class:`Sink`. A compared session is
folded by a second Fold with ``prefix="/compare"`` and ``role`` (e.g. "replay"): the same
entity paths under the prefix, paler and thinner, names suffixed with the role.
"""

from __future__ import annotations

from typing import Any, Protocol

import rerun as rr

from dalog import events as ev
from dalog.view import _text as text
from dalog.view._text import Turn
from dalog.view.layout import MEMORY, Layout, of_start
from dalog.view.style import (
    FIXED,
    NEGATIVE,
    POSITIVE,
    SPLIT_COLOR,
    START,
    VARIANT_MARKERS,
    VARIANT_NAMES,
    Rgb,
    TextMode,
    color_of,
    compare_color,
    rgba,
    shade,
    state_variant,
    variant_color,
)


class Sink(Protocol):
    """Where the fold puts what it derives (columns for files, immediate logs live)."""

    def static(self, path: str, *archetypes: Any) -> None: ...
    def scalar(self, path: str, turn: int, t: int, value: float) -> None: ...
    def text(self, turn: int, t: int, text: str, level: str, path: str = "/log") -> None: ...
    def retract(self, points: list[tuple[str, int]]) -> None: ...


class Fold:
    """Turns a session's events into series, text lines and static styles."""

    def __init__(self, sink: Sink, *, file: str = "", mode: TextMode = TextMode.native,
                 prefix: str = "", role: str = "") -> None:
        self.sink = sink
        self.file = file
        self.mode = mode
        self.prefix = prefix
        self.role = role
        self.start: ev.SessionStart | None = None
        self.layout = Layout(compare=role or None)
        self.cur: Turn | None = None
        self.cumulative: dict[str, int] = {}
        self.counts: dict[str, list[int]] = {}  # particle -> [yes, no]
        self.turns = 0
        self.split_at: dict[tuple[str, str], int] = {}  # (block, parent) -> split turn
        self.splits: list[ev.StateSplit] = []
        self.policies: list[ev.PolicyChange] = []
        self.end: ev.SessionEnd | None = None
        self.true_pairs: set[tuple[str, str]] = set()
        self._styled: set[str] = set()
        self._paths: dict[tuple[str, str, str], tuple[str | None, str, str | None]] = {}
        self.last_t = 0
        # An Undo takes back the last reward: what it drew, its turn, its count
        self._rewarded: tuple[Turn, list[tuple[str, int]], tuple[str, bool] | None] | None = None
        self._restoring = False  # skip the restored snapshots after an Undo

    # ------------------------------------------------------------------ styles
    def _color(self, c: Rgb) -> int:
        return rgba(compare_color(c) if self.prefix else c)

    def _name(self, name: str) -> str:
        return f"{name} · {self.role}" if self.role else name

    def _width(self, width: float) -> float:
        return width * 0.5 if self.prefix else width

    def _style_once(self, path: str, *archetypes: Any) -> None:
        if path not in self._styled:
            self._styled.add(path)
            self.sink.static(path, *archetypes)

    def _style_state(self, path: str, state: str, action: str, *, named: bool = False
                     ) -> None:
        """``named``: the state is part of the name (the memory block's pairs)."""
        variant = state_variant(state)[1]
        c = self._color(variant_color(action, variant))
        if named:
            name = self._name(f"{action} | {state.replace('_', ' ~ ', 1)}")
        else:
            name = self._name(f"{action} \u00b7 {VARIANT_NAMES[variant]}" if variant
                              else action)
        lines = rr.SeriesLines(colors=c, names=name, widths=self._width(2.0))
        if variant:
            self._style_once(path, lines, rr.SeriesPoints(
                colors=c, names=name, markers=VARIANT_MARKERS[variant], marker_sizes=2.5))
        else:
            self._style_once(path, lines)

    def _memory_style(self, path: str, obj: str, word: str, name: str) -> None:
        true = (obj, word) in self.true_pairs
        self._style_once(path, rr.SeriesLines(
            colors=self._color(color_of(word)),
            names=self._name(f"{name} ({'true' if true else 'false'})"),
            widths=self._width(3.0 if true else 1.5)))

    def _scalar(self, path: str, turn: int, t: int, value: float) -> None:
        self.sink.scalar(self.prefix + path, turn, t, value)
        if self._rewarded is not None:
            self._rewarded[1].append((self.prefix + path, turn))

    def _static(self, path: str, *archetypes: Any) -> None:
        self._style_once(self.prefix + path, *archetypes)

    def _text(self, turn: int, t: int, line: str, level: str) -> None:
        self.sink.text(turn, t, line, level, path=f"{self.prefix}/log")

    # ------------------------------------------------------------------ events
    def feed(self, e: ev.Event, t: int) -> None:
        """Fold one event (in write order) with its log time."""
        self.last_t = t
        if isinstance(e, ev.QSnapshot):
            if not self._restoring:
                self._snapshot(e, t)
            return
        if not isinstance(e, ev.StateSplit | ev.PolicyChange | ev.Undo):
            self._rewarded = None  # a reward's effects end at the next input
        if isinstance(e, ev.Perception):
            self._close_open_turn()
            self.cur = Turn(turn=e.turn, object=e.object, t=t)
        elif isinstance(e, ev.Utterance):
            cur = self._turn(e.turn, t)
            cur.text, cur.word, cur.particle, cur.label = e.text, e.word, e.particle, e.label
        elif isinstance(e, ev.Decision):
            self._turn(e.turn, t).decision = e
        elif isinstance(e, ev.Reward):
            self._restoring = False
            self._reward(e, t)
        elif isinstance(e, ev.Undo):
            self._undo(e, t)
        elif isinstance(e, ev.Correction):
            self._correction(e, t)
        elif isinstance(e, ev.StateSplit):
            self._split(e, t)
        elif isinstance(e, ev.PolicyChange):
            self.policies.append(e)
            self._text(e.turn, t, text.policy_line(e), "POLICY")
        elif isinstance(e, ev.SessionStart):
            self._session_start(e, t)
        elif isinstance(e, ev.SessionEnd):
            self._close_open_turn()
            self.end = e
            self._text(e.turn, t, f"#{e.turn} session end: {e.reason} after {e.turns} "
                       "turns", "INFO")
            self._document()

    def finish(self) -> None:
        """End of the stream: an unrewarded last turn is logged, the document completed."""
        self._close_open_turn()
        self._document()

    def _turn(self, turn: int, t: int) -> Turn:
        if self.cur is None or self.cur.turn != turn:
            self._close_open_turn()
            self.cur = Turn(turn=turn, t=t)
        return self.cur

    def _session_start(self, e: ev.SessionStart, t: int) -> None:
        self.start = e
        self.true_pairs = {(p.object, p.word) for p in e.world.true_pairs}
        self.layout.merge(of_start(e))
        self._text(0, t, text.start_line(e), "INFO")
        for p in () if self.prefix else e.world.particles:  # Fig. 3's walks start at 0
            path = f"/utterances/{p}/start"
            self._static(path, rr.SeriesPoints(colors=self._color(START), markers="circle",
                                               marker_sizes=self._width(2.0),
                                               names=self._name("start")))
            self._scalar(path, 0, t, 0.0)
        self._document()

    def _correction(self, e: ev.Correction, t: int) -> None:
        cur = self._turn(e.turn, t)
        cur.corrections += 1
        if e.target == "perception":
            what = f"object {cur.object} -> {e.object}"
            cur.object = e.object
        else:
            old = text.utterance_text(cur.text, cur.word, cur.particle, self.mode)
            new = text.utterance_text(e.text or "", e.word, e.particle, self.mode)
            what = f"utterance \u201c{old}\u201d -> \u201c{new}\u201d ({e.word}, {e.particle})"
            cur.text = e.text or cur.text
            cur.word = e.word or cur.word
            cur.particle = e.particle or cur.particle
        if e.label is not None:
            cur.label = e.label
        self._text(e.turn, t, f"#{e.turn} correction of the {what}"
                   + (f": {e.reason}" if e.reason else ""), "WARN")

    def _split(self, e: ev.StateSplit, t: int) -> None:
        self.splits.append(e)
        self.layout.add_split(e.block, e.parent)
        self.split_at[(e.block, e.parent)] = e.turn
        path = f"/splits/{e.block}/{e.parent}"
        self._static(path, rr.SeriesPoints(colors=self._color(SPLIT_COLOR),
                                           markers="diamond", marker_sizes=6.0,
                                           names=self._name("split")))
        self._scalar(path, e.turn, t, e.probability)
        self._text(e.turn, t, text.split_line(e), "SPLIT")

    def _reward(self, e: ev.Reward, t: int) -> None:
        cur = self.cur
        if cur is None or cur.turn != e.judged_turn:
            self._text(e.turn, t, f"#{e.turn} reward {e.value:+d} for turn {e.judged_turn} "
                       "(no turn open)", "WARN")
            return
        self.cur = None
        self.turns = max(self.turns, cur.turn)
        self._rewarded = (cur, [], None)
        p = cur.particle
        if p is not None and cur.label in ("yes", "no"):
            if p not in self.layout.particles:
                self.layout.particles.append(p)
            yes = cur.label == "yes"
            self._rewarded = (cur, self._rewarded[1], (p, yes))
            self.cumulative[p] = self.cumulative.get(p, 0) + (1 if yes else -1)
            self.counts.setdefault(p, [0, 0])[0 if yes else 1] += 1
            pos = e.value > 0
            path = f"/utterances/{p}/{'positive' if pos else 'negative'}"
            if self.prefix + path not in self._styled:  # (archetypes cost ~0.2 ms each)
                self._static(path, rr.SeriesPoints(
                    colors=self._color(POSITIVE if pos else NEGATIVE),
                    markers="circle" if pos else "up", marker_sizes=self._width(3.0),
                    names=self._name("reward +1" if pos else "reward \u22121")))
            self._scalar(path, cur.turn, t, float(self.cumulative[p]))
        self._text(cur.turn, t, text.turn_line(cur, e.value, self.mode), "INFO")

    def _undo(self, e: ev.Undo, t: int) -> None:
        """The last reward is taken back: its points go (from files; a live view keeps
        them until the new reward redraws the turn), its count is undone, the turn is
        open again, and the restored snapshots that follow are not drawn."""
        done = self._rewarded
        self._text(e.turn, t, f"#{e.turn} reward undone" + (f": {e.reason}" if e.reason
                                                            else ""), "WARN")
        if done is None or done[0].turn != e.turn:
            return
        cur, points, counted = done
        self.sink.retract(points)
        if counted is not None:
            p, yes = counted
            self.cumulative[p] -= 1 if yes else -1
            self.counts[p][0 if yes else 1] -= 1
        self.splits = [s for s in self.splits if s.seq < e.undone_seq]
        self.policies = [s for s in self.policies if s.seq < e.undone_seq]
        for key, turn in list(self.split_at.items()):
            if turn == e.turn and not any(s.block == key[0] and s.parent == key[1]
                                          for s in self.splits):
                del self.split_at[key]
        self.cur = cur
        self._rewarded = None
        self._restoring = True

    def _close_open_turn(self) -> None:
        cur, self.cur = self.cur, None
        if cur is not None and (cur.decision is not None or cur.text):
            self._text(cur.turn, self.last_t, text.turn_line(cur, None, self.mode), "WARN")

    def _snapshot(self, e: ev.QSnapshot, t: int) -> None:
        block, turn, paths = e.block, e.turn, self._paths
        for state, actions in e.states.items():
            split = self.split_at.get((block, state))
            if split is not None and split < turn:
                continue  # the parent's series ends at the split turn
            for action, av in actions.items():
                key = (block, state, action)
                pp = paths.get(key)
                if pp is None:
                    self.layout.add_block(block, actions)
                    pp = self._new_paths(block, state, action, tuple(actions))
                    paths[key] = pp
                ppath, qpath, fixed = pp
                if ppath is not None:
                    self._scalar(ppath, turn, t, av.p)
                self._scalar(qpath, turn, t, av.q)
                if fixed is not None:
                    self._scalar(fixed, turn, t, av.p)

    def _new_paths(self, block: str, state: str, action: str, actions: tuple[str, ...]
                   ) -> tuple[str | None, str, str | None]:
        qpath = f"/q/{block}/{state}/{action}"
        self._style_state(self.prefix + qpath, state, action, named=block == MEMORY)
        ppath: str | None
        fixed: str | None = None
        if block != MEMORY:
            ppath = f"/probabilities/{block}/{state}/{action}"
            self._style_state(self.prefix + ppath, state, action)
            if self.layout.fixed == (block, action):
                particle, variant = state_variant(state)
                fixed = f"/utterances/{particle}/fixed/{state}"
                self._static(fixed, rr.SeriesLines(
                    colors=self._color(shade(FIXED, variant)),
                    names=self._name(f"P({action} | {state})"), widths=self._width(2.5)))
        elif set(actions) == {"consistent", "inconsistent"}:
            # stepwise: one series per (object, word) pair, P(consistent)
            ppath = f"/memory/{state}" if action == "consistent" else None
            if ppath is not None:
                obj, _, word = state.partition("_")
                self._memory_style(self.prefix + ppath, obj, word, f"{obj} ~ {word}")
        else:
            # switching: P(word | object)
            ppath = f"/memory/{state}/{action}"
            self._memory_style(self.prefix + ppath, state, action, f"P({action} | {state})")
        return ppath, qpath, fixed

    def _document(self) -> None:
        if self.start is None:
            return
        md = text.document(self.start, file=self.file, turns=self.turns, counts=self.counts,
                           splits=self.splits, policies=self.policies, end=self.end)
        self.sink.static(f"{self.prefix}/session", rr.TextDocument(
            text.shown(md, self.mode), media_type=rr.MediaType.MARKDOWN))
