"""The pure part of a live session: the turn protocol over a learner, no I/O, no clock.

:class:`SessionCore` numbers the inputs, asks :mod:`dalog.world.protocol` whether each may come
now (phrasing a refusal for the operator), checks it against its schema, steps the
learner and returns the events to record, in order. :class:`dalog.record.session.Session` joins
it to a durable writer and a clock; see that module for the inputs and their rules.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from typing import Any, Final, Literal

import msgspec

from dalog import events as ev
from dalog import learners as learner_registry
from dalog.errors import ProtocolError
from dalog.world import check_object, check_particle, check_word, default_world, label
from dalog.world.lexicon import Lexicon, parse
from dalog.world.protocol import DECIDED, IDLE, Kind, Reason, TurnCursor, refused

EndReason = Literal["completed", "operator_quit", "interrupted"]


#: How the operator is told why an input is refused (``{turn}``: the current turn).
_OPERATOR_TEXT: Final[Mapping[Reason, str]] = {
    "awaits_reward": "turn {turn} awaits its reward (+ or -) before a new perception",
    "has_perception": "turn {turn} already has a perception; send a correction to replace it",
    "no_perception": "an utterance needs a perception first (turn {next} has none)",
    "has_utterance": "turn {turn} already has an utterance; send a correction to replace it",
    "not_open": "nothing to correct: no turn is open",
    "no_utterance": "turn {turn} has no utterance to correct yet",
    "no_decision": "a reward needs a decision to judge",
    "judged": "a reward needs a decision to judge (turn {turn} is already judged)",
    "no_reward": "nothing to undo: a reward can be undone once, before the next turn begins",
    "turn_begun": "nothing to undo: turn {turn} has begun (a reward can be undone only "
                  "before the next perception)",
}

_ENCODE: Final = msgspec.json.Encoder().encode


@functools.cache
def _decoder(cls: type[ev.Event]) -> msgspec.json.Decoder[Any]:
    return msgspec.json.Decoder(cls)


def check_input(event: ev.Event) -> None:
    """ProtocolError unless ``event`` fits its schema (names, string lengths, ranges)."""
    cls = type(event)
    try:
        _decoder(cls).decode(_ENCODE(event))
    except (msgspec.MsgspecError, UnicodeError, ValueError) as exc:
        kind = ev.kind_of(cls)
        raise ProtocolError(f"the {kind} does not fit its schema: {exc}") from None


class SessionCore:
    """The pure turn protocol over a learner; returns the events to record, in order."""

    def __init__(self, start: ev.SessionStart, *, lexicon: Lexicon | None = None) -> None:
        self.start = start
        self.world = start.world
        self.lexicon = lexicon
        self.learner = learner_registry.get(start.learner)
        self._state: Any = self.learner.init(start)
        self._next_seq = start.seq + 1
        self._decision: ev.Decision | None = None  # the current turn's last decision

    # -- helpers ---------------------------------------------------------------
    @property
    def _cursor(self) -> TurnCursor:
        """Where the session is in the turn protocol (held in the learner's state)."""
        cursor: TurnCursor = self._state.cursor
        return cursor

    @property
    def closed(self) -> bool:
        """True once the session end is recorded."""
        return self._cursor.ended

    @property
    def turn(self) -> int:
        """The index of the current (or last) turn; 0 before the first perception."""
        return self._cursor.turn

    @property
    def answered(self) -> int:
        """How many turns have been rewarded."""
        c = self._cursor
        return c.turn if c.phase == IDLE else c.turn - 1

    @property
    def awaiting_reward(self) -> bool:
        return self._cursor.phase == DECIDED

    @property
    def last_decision(self) -> ev.Decision | None:
        return self._decision

    @property
    def can_undo(self) -> bool:
        """True while the last reward may be undone (before the next perception)."""
        c = self._cursor
        return not c.ended and refused(c, "undo") is None

    def _refuse(self, kind: Kind) -> None:
        """Raise ProtocolError, phrased for the operator, unless ``kind`` may come now."""
        c = self._cursor
        reason = refused(c, kind)
        if reason is None:
            return
        if reason == "judged" and c.turn == 0:
            reason = "no_decision"  # nothing was judged yet
        raise ProtocolError(_OPERATOR_TEXT[reason].format(turn=c.turn, next=c.turn + 1))

    def _feed(self, make: Callable[[int, int], ev.Event]) -> list[ev.Event]:
        if self.closed:
            raise ProtocolError("the session is closed")
        event = make(self._next_seq, self._cursor.turn)
        check_input(event)
        self._state, derived = self.learner.step(self._state, event)
        out = [event, *derived]
        self._next_seq = out[-1].seq + 1
        for e in derived:
            if isinstance(e, ev.Decision):
                self._decision = e
        return out

    # -- inputs ----------------------------------------------------------------
    def perceive(self, obj: str, source: Literal["camera", "operator", "simulated"],
                 confidence: float | None = None) -> list[ev.Event]:
        self._refuse("perception")
        check_object(self.world, obj)
        out = self._feed(lambda s, n: ev.Perception(seq=s, turn=n + 1, object=obj,
                                                    source=source, confidence=confidence))
        self._decision = None
        return out

    def parse_text(self, text: str) -> tuple[str, str]:
        """(word, particle) of an utterance text, or a ParseError saying why not."""
        p = parse(text, self.lexicon)
        return p.word, p.particle

    def hear(self, text: str, word: str | None = None,
             particle: str | None = None) -> list[ev.Event]:
        """Record an utterance (parsed from ``text`` unless word and particle are given)."""
        self._refuse("utterance")
        if word is None or particle is None:
            word, particle = self.parse_text(text)
        else:
            check_word(self.world, word)
            check_particle(self.world, particle)
        lab = label(self.world, self._object(), word)
        w, p = word, particle
        return self._feed(lambda s, n: ev.Utterance(seq=s, turn=n, text=text, word=w,
                                                    particle=p, label=lab))

    def correct(self, *, obj: str | None = None, text: str | None = None,
                word: str | None = None, particle: str | None = None,
                reason: str = "") -> list[ev.Event]:
        """Replace this turn's perception (``obj``) or utterance (``text``) before the reward."""
        self._refuse("perception_correction")
        if (obj is None) == (text is None):
            raise ProtocolError("a correction replaces either the object or the utterance")
        if obj is not None:
            check_object(self.world, obj)
            c = self._cursor
            lab = label(self.world, obj, self.world.words[c.word]) if c.word >= 0 else None
            return self._feed(lambda s, n: ev.Correction(
                seq=s, turn=n, target="perception", object=obj, label=lab, reason=reason))
        assert text is not None
        self._refuse("utterance_correction")
        if word is None or particle is None:
            word, particle = self.parse_text(text)
        w, p = word, particle
        lab = label(self.world, self._object(), w)
        return self._feed(lambda s, n: ev.Correction(
            seq=s, turn=n, target="utterance", text=text, word=w, particle=p, label=lab,
            reason=reason))

    def reward(self, value: int, latency_s: float | None = None) -> list[ev.Event]:
        self._refuse("reward")
        if value not in (1, -1):
            raise ProtocolError(f"a reward is +1 or -1, not {value}")
        v: Literal[1, -1] = 1 if value == 1 else -1
        return self._feed(lambda s, n: ev.Reward(seq=s, turn=n, value=v, judged_turn=n,
                                                 latency_s=latency_s))

    def undo(self, reason: str = "") -> list[ev.Event]:
        """Take back the last reward (before the next perception): the Undo and the
        restored tables (one QSnapshot per block)."""
        if self.closed:
            raise ProtocolError("the session is closed")
        self._refuse("undo")
        undone = self._cursor.reward_seq
        out = self._feed(lambda s, n: ev.Undo(seq=s, turn=n, undone_seq=undone,
                                              reason=reason))
        return out

    def end(self, reason: EndReason) -> list[ev.Event]:
        answered = max(self.answered, 0)
        return self._feed(lambda s, n: ev.SessionEnd(seq=s, turn=n, reason=reason,
                                                     turns=answered))

    def _object(self) -> str:
        """The current turn's (corrected) object."""
        return self.world.objects[self._cursor.obj]

    @property
    def current_object(self) -> str | None:
        """The open (or last) turn's object, as corrected (None before the first turn)."""
        obj = self._cursor.obj
        return None if obj < 0 else self.world.objects[obj]


def make_session_start(
    *, learner: str, participant: str, params: Mapping[str, Any] | None = None,
    seed: int | None = None, experiment: str = "", operator: str = "",
    metadata: Mapping[str, Any] | None = None, world: ev.World | None = None,
    lexicon: str = "",
) -> ev.SessionStart:
    """A validated session start (parameters checked and completed with defaults).

    ``seed`` None: a fresh one (:func:`dalog.learners.rng.fresh_seed`), recorded in the start.
    """
    if seed is None:
        from dalog.learners.rng import fresh_seed

        seed = fresh_seed()
    start = learner_registry.make_start(
        learner, params or {}, seed=seed, world=world or default_world(),
        participant=participant, experiment=experiment, operator=operator,
        metadata=dict(metadata or {}), lexicon=lexicon)
    check_input(start)
    return start
