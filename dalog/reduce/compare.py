"""Comparing recordings: where a recording and its re-reduction first differ (``dalog
verify``: :func:`verify_events`, a stream), and what differs between two recordings of
the same inputs (``dalog diff``). Pure: event streams in, results out."""

from __future__ import annotations

import collections
import itertools
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

import msgspec

from dalog import events as ev
from dalog.errors import DalogError, FileFormatError
from dalog.learners import get as get_learner
from dalog.learners.params import params_of
from dalog.reduce.fold import Divergence, derive_groups


def start_of(events: Sequence[ev.Event], where: str) -> ev.SessionStart:
    """The SessionStart that must open a recording's events."""
    if not events or not isinstance(events[0], ev.SessionStart):
        raise FileFormatError(f"{where}: no session start at the beginning of the recording")
    return events[0]


class Mismatch(msgspec.Struct, frozen=True):
    index: int
    turn: int
    topic: str
    field: str
    recorded: str
    recomputed: str

    def line(self) -> str:
        return (f"turn {self.turn}, {self.topic}, field '{self.field}': recorded "
                f"{self.recorded}, recomputed {self.recomputed}")


def _last_snapshots(events: Iterable[ev.Event]) -> dict[str, ev.QSnapshot]:
    last: dict[str, ev.QSnapshot] = {}
    for e in events:
        if isinstance(e, ev.QSnapshot):
            last[e.block] = e
    return last


def _probabilities(last: dict[str, ev.QSnapshot]) -> dict[tuple[str, str, str], float]:
    return {(b, s, a): av.p for b, snap in last.items() for s, acts in snap.states.items()
            for a, av in acts.items()}


def final_probabilities(events: Iterable[ev.Event]) -> dict[tuple[str, str, str], float]:
    return _probabilities(_last_snapshots(events))


def compare_last(a: dict[str, ev.QSnapshot], b: dict[str, ev.QSnapshot]
                 ) -> tuple[tuple[str, str, str, float | None, float | None], ...]:
    fa, fb = _probabilities(a), _probabilities(b)
    keys = list(fa) + [k for k in fb if k not in fa]
    return tuple((*k, fa.get(k), fb.get(k)) for k in keys)


def compare_final(a: Iterable[ev.Event], b: Iterable[ev.Event]
                 ) -> tuple[tuple[str, str, str, float | None, float | None], ...]:
    return compare_last(_last_snapshots(a), _last_snapshots(b))


def _first_field(a: Any, b: Any, path: str) -> tuple[str, Any, Any] | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in list(a) + [k for k in b if k not in a]:
            if k not in a or k not in b:
                return (f"{path}.{k}".lstrip("."), a.get(k, "<absent>"), b.get(k, "<absent>"))
            found = _first_field(a[k], b[k], f"{path}.{k}")
            if found:
                return found
        return None
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            found = _first_field(x, y, f"{path}[{i}]")
            if found:
                return found
        return None
    return None if a == b else (path.lstrip(".") or "<event>", a, b)


def event_mismatch(index: int, recorded: ev.Event | None,
                   recomputed: ev.Event | None) -> Mismatch | None:
    """Where two events differ (None when equal); either may be missing."""
    if recorded == recomputed:
        return None
    some = recorded if recorded is not None else recomputed
    assert some is not None
    topic = ev.TOPICS[type(some)]
    if recorded is None or recomputed is None or type(recorded) is not type(recomputed):
        return Mismatch(index=index, turn=some.turn, topic=topic, field="<event>",
                        recorded=_kind(recorded), recomputed=_kind(recomputed))
    found = _first_field(msgspec.to_builtins(recorded), msgspec.to_builtins(recomputed), "")
    assert found is not None
    field, a, b = found
    return Mismatch(index=index, turn=recorded.turn, topic=topic, field=field,
                    recorded=repr(a), recomputed=repr(b))


def _kind(e: ev.Event | None) -> str:
    return "nothing" if e is None else f"a {ev.kind_of(type(e))} event"


def first_mismatch(recorded: Sequence[ev.Event], recomputed: Sequence[ev.Event], *,
                   finished: bool) -> Mismatch | None:
    """The first difference between a recording and its re-reduction (None: identical).

    An unfinished recording must be a prefix of the re-reduction.
    """
    n = max(len(recorded), len(recomputed))
    for i in range(n):
        a = recorded[i] if i < len(recorded) else None
        b = recomputed[i] if i < len(recomputed) else None
        if a is None and not finished:
            return None
        m = event_mismatch(i, a, b)
        if m is not None:
            return m
    return None


class DiffResult(msgspec.Struct, frozen=True):
    a: str
    b: str
    turns: int
    #: first turn where the two recordings' decisions chose differently (closed loop)
    first_choice_difference: int | None
    #: first turn where a learner's own draw would have chosen otherwise than recorded
    first_divergence_a: int | None
    first_divergence_b: int | None
    divergences_a: int
    divergences_b: int
    splits_a: tuple[tuple[int, str, str], ...]
    splits_b: tuple[tuple[int, str, str], ...]
    final: tuple[tuple[str, str, str, float | None, float | None], ...]


class _Side:
    """One recording of a diff, read once, an input at a time: what the diff needs of it
    is taken as its events pass (the derived events since the last input, held only until
    paired with the other side's)."""

    def __init__(self, events: Iterable[ev.Event], name: str) -> None:
        self._events = iter(events)
        start = next(self._events, None)
        if not isinstance(start, ev.SessionStart):
            raise FileFormatError(f"{name}: no session start at the beginning of the "
                                  "recording")
        self._learner = get_learner(start.learner)
        self._params = params_of(self._learner.params_type, dict(start.params))
        self.decisions: collections.deque[ev.Decision] = collections.deque()
        self.pairing = True  # decisions are kept for pairing until a difference is found
        self.inputs = 0
        self.divergent = 0
        self.first_divergence: int | None = None
        self.splits: list[tuple[int, str, str]] = []
        self.last: dict[str, ev.QSnapshot] = {}
        self.kept = 0  # rewards not undone (as protocol.kept_rewards counts them)
        self._held: int | None = None  # the seq of a reward an Undo may still take back

    def next_input(self) -> ev.Event | None:
        """The next input event (without its seq; session starts aside), or None at the
        end; the derived events on the way are taken."""
        for e in self._events:
            if not ev.is_input(e):
                self._derived(e)
                continue
            if isinstance(e, ev.SessionStart):
                continue
            self.inputs += 1
            self._count_reward(e)
            return ev.without_seq(e)
        if self._held is not None:
            self.kept += 1
            self._held = None
        return None

    def _count_reward(self, e: ev.Event) -> None:
        if self._held is not None:
            if isinstance(e, ev.Undo) and e.undone_seq == self._held:
                self._held = None
                return
            self.kept += 1
            self._held = None
        if isinstance(e, ev.Reward):
            self._held = e.seq

    def _derived(self, e: ev.Event) -> None:
        if isinstance(e, ev.Decision):
            if self.pairing:
                self.decisions.append(e)
            if self._learner.divergences(e, self._params):
                self.divergent += 1
                if self.first_divergence is None:
                    self.first_divergence = e.turn
        elif isinstance(e, ev.QSnapshot):
            self.last[e.block] = e
        elif isinstance(e, ev.StateSplit):
            self.splits.append((e.turn, e.block, e.parent))


def _choices(d: ev.Decision) -> tuple[dict[str, str], str, str]:
    return {k: c.action for k, c in d.blocks.items()}, d.motion, d.speech


def _first_choice(a: _Side, b: _Side) -> int | None:
    """The turn of the first pair of decisions (in order) that chose differently, once
    both sides hold one; None while they agree."""
    while a.decisions and b.decisions:
        x, y = a.decisions.popleft(), b.decisions.popleft()
        if _choices(x) != _choices(y):
            a.pairing = b.pairing = False
            a.decisions.clear()
            b.decisions.clear()
            return x.turn
    return None


def diff_streams(a: Iterable[ev.Event], b: Iterable[ev.Event], *, name_a: str = "A",
                 name_b: str = "B") -> DiffResult:
    """Compare two recordings of the same inputs (e.g. a file and its replay), each read
    once, side by side: memory is bounded by what the result holds (splits, last
    snapshots), not by the recordings' length."""
    sa, sb = _Side(a, name_a), _Side(b, name_b)
    first_choice: int | None = None
    while True:
        x, y = sa.next_input(), sb.next_input()
        if first_choice is None:
            first_choice = _first_choice(sa, sb)
        if x is None or y is None:
            break
        if x != y:
            raise DalogError(f"{name_a} and {name_b} do not hold the same inputs: they differ "
                             f"at turn {x.turn} ({ev.kind_of(type(x))} vs "
                             f"{ev.kind_of(type(y))})")
    rest = sa if x is not None else sb
    while rest.next_input() is not None:  # count the longer side's inputs
        pass
    if sa.inputs != sb.inputs:
        raise DalogError(f"{name_a} and {name_b} do not hold the same inputs: {sa.inputs} "
                         f"vs {sb.inputs} input events")
    return DiffResult(
        a=name_a, b=name_b, turns=sa.kept, first_choice_difference=first_choice,
        first_divergence_a=sa.first_divergence, first_divergence_b=sb.first_divergence,
        divergences_a=sa.divergent, divergences_b=sb.divergent,
        splits_a=tuple(sa.splits), splits_b=tuple(sb.splits),
        final=compare_last(sa.last, sb.last))


class DivergenceCounts:
    """Takes the divergences of a re-reduction (as :class:`dalog.reduce.fold.Tally` appends
    them) and keeps only what a replay's summary says of them (as
    :class:`dalog.reduce.fold.DivergenceReport` computes it), in constant memory."""

    def __init__(self) -> None:
        self.count = 0
        self.first_turn: int | None = None
        self._blocks: dict[str, int] = {}

    def append(self, divergence: Divergence) -> None:
        self.count += 1
        if self.first_turn is None:
            self.first_turn = divergence.turn
        for b in divergence.blocks:
            self._blocks[b] = self._blocks.get(b, 0) + 1

    def __iter__(self) -> Iterator[Divergence]:
        return iter(())

    def by_block(self) -> dict[str, int]:
        return dict(self._blocks)


class VerifyResult(msgspec.Struct, frozen=True):
    file: str
    ok: bool
    events: int
    #: the file is complete (MCAP footer) and its session closed (a SessionEnd)
    finished: bool
    mismatch: Mismatch | None
    #: where an unfinished recording was cut: the first event its last group lacks
    #: (e.g. "decision of turn 5"; empty: the last group is complete)
    cut_before: str = ""


def verify_events(events: Iterable[ev.Event], *, name: str,
                  file_finished: Callable[[], bool]) -> VerifyResult:
    """Re-reduce a recorded stream with its own learner, parameters and seed and compare,
    as streams: the recording is read once, side by side with its re-reduction (between
    them at most a group), so memory does not grow with the session. An unclosed session
    (no SessionEnd) must be a prefix of its re-reduction; a last input left without its
    decision (a cut between them) is left out of both and named. ``file_finished`` is
    asked once the stream is read (a file's footer is known at its end)."""
    pending: collections.deque[ev.Event] = collections.deque()
    count = 0
    last: ev.Event | None = None
    read_all = False

    def recorded() -> Iterator[ev.Event]:
        nonlocal count, last, read_all
        for e in events:
            count += 1
            last = e
            pending.append(e)
            yield e
        read_all = True

    stream = recorded()
    first = next(stream, None)
    start = start_of([first] if first is not None else [], name)
    groups, tally = derive_groups(itertools.chain([start], stream),
                                  forced="replay" in start.metadata)
    tally.divergences = DivergenceCounts()  # type: ignore[assignment]  # (not kept)
    mismatch: Mismatch | None = None
    missing: ev.Event | None = None  # the first recomputed event the recording lacks
    i = 0
    try:
        for e, derived, _ in groups:
            for b in (e, *derived):
                a = pending.popleft() if pending else None
                if a is None:  # the recording ended (the re-reduction read it all)
                    missing = b
                    break
                mismatch = event_mismatch(i, a, b)
                if mismatch is not None:
                    if read_all and not pending:  # its last event: an open input?
                        for _ in groups:
                            pass
                        if tally.open_input is a:
                            mismatch, missing = None, b
                    break
                i += 1
            if mismatch is not None or missing is not None:
                break
        else:
            if pending and not (len(pending) == 1 and tally.open_input is pending[0]):
                mismatch = event_mismatch(i, pending[0], None)
    except DalogError as exc:
        raise DalogError(f"{name}: cannot re-reduce: {exc}") from None
    for _ in stream:  # the rest is still read: counted, and checked to the end
        pass
    closed = isinstance(last, ev.SessionEnd)
    if missing is not None and closed and mismatch is None:
        mismatch = event_mismatch(i, None, missing)  # a closed session lacks events
    cut = ""
    if not closed and mismatch is None:
        if tally.open_input is not None:
            cut = f"decision of turn {tally.open_input.turn}"
        elif missing is not None:
            cut = f"{ev.kind_of(type(missing))} of turn {missing.turn}"
    return VerifyResult(file=name, ok=mismatch is None, events=count,
                        finished=file_finished() and closed, mismatch=mismatch,
                        cut_before=cut)


def verify_stream(recorded: Sequence[ev.Event], *, file_finished: bool, name: str
                  ) -> VerifyResult:
    """:func:`verify_events` of a list of events read from a file (complete or not)."""
    return verify_events(recorded, name=name, file_finished=lambda: file_finished)
