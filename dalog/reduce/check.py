"""What a recording means, checked on every read: the turn protocol over a stream.

Every typed read of a recording (:class:`dalog.mcap.Recording`: ``info``, ``table``,
``export``, ``view``, ``figure``, ``diff``, ``recover``, ``verify``, ``replay``,
``sweep``, ``dalog.load`` and the Python API) passes each event through a
:class:`StreamCheck` before its consumer sees it. It holds one
:class:`~dalog.world.protocol.TurnCursor` and the session's world, so it is a streaming pass in
constant memory, and it refuses the first event that breaks one of the :data:`RULES` with
one line naming the file, the turn, the seq and the rule (a
:class:`~dalog.errors.ProtocolError`)::

    a.mcap: turn 3, seq 9 (reward): breaks the rule 'a reward judges the decision of
    the open turn': no decision in this turn to reward

The turn order itself is :func:`dalog.world.protocol.advance`, the one implementation the
learners and the live session use; parameters are checked by the learner's own parameter
type (:func:`dalog.learners.params_from_mapping`), the world by
:func:`dalog.world.check_world`.

A recording may end anywhere (an unfinished file, a session cut between an utterance and
its decision): the check asks nothing of the end of a stream. A damaged file can still be
inspected: readers opened ``lenient`` (``--lenient`` on every read command, or the
environment variable ``DALOG_LENIENT=1``) turn the first violation into one warning and
read on without checking the rest (the re-reducing commands, ``verify``, ``replay`` and
``sweep``, stay strict: a learner cannot fold a stream that breaks its protocol).

An unfinished file whose reader skipped damaged bytes (it resynchronised on the next
whole record) lost what they held: the check is told of the gap (:meth:`StreamCheck.gap`)
and refuses the file there, by the rule ``whole``, like any violation: every reader
refuses it alike (``--lenient`` reads past it with a warning; ``dalog recover`` keeps the
file up to the damage). A stream without a session start is no recording
(:meth:`StreamCheck.finish`). A torn tail (the incomplete group a crash left) is no
violation: it is dropped, and said so.

Derived events are checked for where they stand, not for their values (``dalog verify``
re-derives those): a Decision comes right after the utterance or correction it answers,
names its (corrected) object, word and particle and has its turn; snapshots, splits and
policy changes come after a reward or an undo, with its turn; nothing follows a
perception, a session start or a session end.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Final

from dalog import events as ev
from dalog.errors import (
    DalogError,
    DamagedError,
    FileFormatError,
    ParameterError,
    ProtocolError,
    WorldError,
)
from dalog.world import protocol

#: The rules a recording must follow (key: what an error and the docs call them).
RULES: Final[dict[str, str]] = {
    "start": "a recording starts with its session start (turn 0)",
    "one-recording": "one session start per file: one recording per file",
    "seq": "seq strictly increases",
    "parameters": "the learner is known and its parameters, seed and world are valid",
    "names": "names are in the session's world",
    "turn-order": "a turn is perception, utterance, decision, reward, turn after turn",
    "reward": "a reward judges the decision of the open turn",
    "undo": "an undo takes back the turn's reward before the next perception",
    "correction": "a correction replaces the open turn's perception or utterance",
    "derived": "derived events follow the input that causes them, with its turn",
    "end": "nothing comes after the session end",
    "whole": "a recording has no damaged bytes between its records",
}

#: The environment variable that makes readers lenient by default (``--lenient``).
LENIENT_ENV: Final = "DALOG_LENIENT"

_BY_KIND: Final[dict[type[ev.Event], str]] = {
    ev.Perception: "turn-order", ev.Utterance: "turn-order", ev.Reward: "reward",
    ev.Undo: "undo", ev.Correction: "correction", ev.SessionEnd: "end",
}
#: The topics of derived events (a reader that does not decode one still places it).
DERIVED_TOPICS: Final[dict[str, type[ev.Event]]] = {
    ev.TOPICS[cls]: cls for cls in ev.DERIVED_TYPES}
_AFTER_REWARD: Final[frozenset[type[ev.Event]]] = frozenset(
    (ev.QSnapshot, ev.StateSplit, ev.PolicyChange))
_NOTHING: Final[frozenset[type[ev.Event]]] = frozenset()
_DECISION: Final[frozenset[type[ev.Event]]] = frozenset((ev.Decision,))
_V1_MAX_SEED: Final = 2**63 - 1


def lenient_default() -> bool:
    """Whether readers are lenient unless told otherwise (``DALOG_LENIENT``)."""
    return os.environ.get(LENIENT_ENV, "") not in ("", "0")


@contextmanager
def lenient_reads(on: bool = True) -> Iterator[None]:
    """Readers opened inside the block (and worker processes started inside it) are
    lenient if ``on``; the previous default comes back after it."""
    old = os.environ.get(LENIENT_ENV)
    os.environ[LENIENT_ENV] = "1" if on else "0"
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(LENIENT_ENV, None)
        else:
            os.environ[LENIENT_ENV] = old


def _kind(e: ev.Event) -> str:
    return ev.kind_of(type(e))


class StreamCheck:
    """The protocol check of one recording's stream, event by event (module doc).

    :meth:`event` takes every decoded event in file order, :meth:`derived_topic` a
    derived event its reader left undecoded (placed by its topic). Both raise one-line
    :class:`ProtocolError` s naming ``name``, the turn, the seq and the rule.
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self.world: ev.World | None = None
        self.cursor = protocol.START
        self.last_seq = -1
        #: the input the derived events now coming belong to
        self.input: ev.Event | None = None
        #: derived event types that may come now
        self.allowed: frozenset[type[ev.Event]] = _NOTHING
        #: the last input decides (a Decision must come before the next input)
        self.undecided = False
        #: a lenient reader read on past a violation (nothing more is checked)
        self.lenient_past = False

    # ---- errors

    def error(self, e: ev.Event, rule: str, why: str) -> ProtocolError:
        return ProtocolError(f"{self.name}: turn {e.turn}, seq {e.seq} ({_kind(e)}): "
                             f"breaks the rule '{RULES[rule]}': {why}")

    def _refused(self, e: ev.Event, exc: DalogError) -> ProtocolError:
        why = str(exc)
        prefix = f"{_kind(e)} at turn {e.turn} (seq {e.seq}): "
        if why.startswith(prefix):
            why = why[len(prefix):]
        if isinstance(exc, WorldError):
            return self.error(e, "names", why)
        if isinstance(e, ev.SessionStart):
            return self.error(e, "one-recording", why)
        if self.cursor.ended:
            return self.error(e, "end", why)
        return self.error(e, _BY_KIND.get(type(e), "derived"), why)

    # ---- events

    def event(self, e: ev.Event) -> None:
        """Check one event (in file order); ProtocolError if it breaks a rule."""
        seq = e.seq
        if seq <= self.last_seq:
            raise self.error(e, "seq", f"seq {seq} after seq {self.last_seq}")
        self.last_seq = seq
        cls = type(e)
        if cls in _AFTER_REWARD or cls is ev.Decision:
            self._derived(e, cls)
            return
        if self.world is None:
            self._start(e)
            return
        if self.undecided:
            assert self.input is not None
            raise self.error(self.input, "derived",
                             f"no decision follows it (the next event is the {_kind(e)} "
                             f"of seq {seq})")
        try:
            cursor, step = protocol.advance(self.cursor, e, self.world)
        except (ProtocolError, WorldError) as exc:
            raise self._refused(e, exc) from None
        self.cursor, self.input = cursor, e
        if step == protocol.DECIDE:
            self.allowed, self.undecided = _DECISION, True
        elif step in (protocol.REWARD, protocol.UNDO):
            self.allowed = _AFTER_REWARD
        else:
            self.allowed = _NOTHING

    def gap(self, start: int, end: int) -> None:
        """The reader skipped damaged bytes ``start``-``end``: what they held is lost, so
        the stream cannot be checked past them (a ProtocolError: ``--lenient`` reads on
        unchecked, ``dalog recover`` keeps the file up to the damage)."""
        raise DamagedError(
            f"{self.name}: damaged bytes {start}-{end} ({end - start} bytes): breaks the "
            f"rule '{RULES['whole']}': what they held is lost; 'dalog recover' keeps the "
            "file up to them, --lenient reads past them")

    def finish(self) -> None:
        """The end of the stream: it must have had its session start (a lenient read that
        went on past a violation in it does not ask)."""
        if self.world is None and not self.lenient_past:
            raise FileFormatError(f"{self.name}: no session start (not a dalog recording, "
                                  "or cut before its first message)")

    def derived_topic(self, topic: str) -> None:
        """Check a derived event of ``topic`` that its reader did not decode (its place
        only). Inputs must be decoded and given to :meth:`event`."""
        cls = DERIVED_TOPICS[topic]
        if cls not in self.allowed:
            assert self.input is not None or self.world is None
            where = self.input
            if where is None:
                raise ProtocolError(f"{self.name}: a {ev.kind_of(cls)} before the session "
                                    f"start: breaks the rule '{RULES['start']}'")
            raise self.error(where, "derived", f"a {ev.kind_of(cls)} follows it")
        if cls is ev.Decision:
            self.allowed, self.undecided = _NOTHING, False

    def _derived(self, e: ev.Event, cls: type[ev.Event]) -> None:
        if cls not in self.allowed:
            if self.world is None:
                raise self.error(e, "start", "the stream does not start with a session start")
            assert self.input is not None
            raise self.error(e, "derived", f"it cannot follow the {_kind(self.input)} of "
                             f"seq {self.input.seq}")
        assert self.input is not None
        if e.turn != self.input.turn:
            raise self.error(e, "derived", f"its input, the {_kind(self.input)} of seq "
                             f"{self.input.seq}, is of turn {self.input.turn}")
        if cls is ev.Decision:
            assert isinstance(e, ev.Decision) and self.world is not None
            c, w = self.cursor, self.world
            answers = (w.objects[c.obj], w.words[c.word], w.particles[c.particle])
            if (e.object, e.word, e.particle) != answers:
                raise self.error(e, "derived", "it answers (object, word, particle) = "
                                 f"{(e.object, e.word, e.particle)}, the turn's input is "
                                 f"{answers}")
            self.allowed, self.undecided = _NOTHING, False

    def _start(self, e: ev.Event) -> None:
        """The first event: a valid SessionStart."""
        if not isinstance(e, ev.SessionStart):
            raise self.error(e, "start", "the stream does not start with a session start")
        if e.turn != 0:
            raise self.error(e, "start", f"a session start has turn 0, not {e.turn}")
        from dalog.learners import check_seed, params_from_mapping
        from dalog.world import check_world

        try:
            params_from_mapping(e.learner, e.params)
            if e.schema_version >= 2:
                check_seed(e.seed)
            elif not 0 <= e.seed <= _V1_MAX_SEED:  # (v1 allowed seeds below 2**63)
                raise ParameterError(f"seed = {e.seed} is out of range: allowed [0, 2**63)")
            check_world(e.world, "the session's world")
        except (ParameterError, WorldError) as exc:
            raise self.error(e, "parameters", str(exc)) from None
        self.world, self.input, self.allowed = e.world, e, _NOTHING


def check_events(events: list[ev.Event], name: str = "<stream>") -> None:
    """Check a whole stream (tests, small streams); ProtocolError at its first violation."""
    check = StreamCheck(name)
    for e in events:
        check.event(e)
