"""The turn protocol, once: which input may come when, and what it means.

CONTRACTS.md: a turn is Perception (opens turn ``t + 1``, only after turn ``t`` was
rewarded) -> Utterance (needs the turn's perception and no utterance yet) -> Decision ->
[Correction -> Decision (attempt + 1)]* -> Reward (needs a decision of the open turn,
``judged_turn == turn``; closes the turn) -> [Undo -> [Correction -> Decision]* -> Reward]*.
A Correction needs an open turn; one of the utterance also needs the utterance (a
perception correction before it only replaces the object). An Undo takes back the turn's
Reward (``undone_seq`` = its seq) before the next Perception, at most once per reward: the
turn is open again and awaits a new Reward for its last decision. Nothing comes after the
SessionEnd, and the stream starts with its only SessionStart.

Pure and immutable. Every consumer of inputs uses this module: ``Learner.step``, the
batch compiler (``dalog.learners.batch``) and the live :class:`dalog.record.session.SessionCore`.

* :class:`TurnCursor` is where a session is in the protocol: the phase of its last turn,
  the turn, the turn's object/word/particle (indices into the world's names, -1 unknown),
  the attempt of its last decision, and whether the session has ended (the phase is kept,
  so the last turn's state stays known).
* :func:`advance` checks one input event against a cursor and returns the next cursor and
  the :data:`Step` (what the event means: opened a turn, amended its perception, decide,
  reward, undo, end), or raises :class:`ProtocolError` (naming kind, turn and seq) or, for names
  the world does not know, :class:`dalog.errors.WorldError`.
* :data:`RULES` / :func:`refusal` say which turn input may come in which phase, as a
  :data:`Reason`; :func:`advance` phrases reasons for recordings, a live session phrases
  them for its operator.
* :func:`require_start`: a stream's first event must be its SessionStart.
* :func:`without_undone` / :func:`kept_rewards`: a stream without its undone rewards (and
  their Undo events, and the events derived from either), for consumers that count or
  fold only what the person finally meant (analyses, the batch compiler).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
from typing import Final, Literal

import msgspec

from dalog.errors import ProtocolError
from dalog.events import (
    Correction,
    Event,
    Perception,
    Reward,
    SessionEnd,
    SessionStart,
    Undo,
    Utterance,
    World,
    is_input,
)
from dalog.world import check_object, check_particle, check_word

# Phases of a turn.
IDLE: Final = 0  # no turn open (start, or the last turn was rewarded)
PERCEIVED: Final = 1  # the turn's perception arrived, no utterance yet
DECIDED: Final = 2  # a decision was made, waiting for the reward

#: What an accepted input means (the second value :func:`advance` returns).
Step = int
OPEN: Final[Step] = 0  # a Perception opened a turn
AMEND: Final[Step] = 1  # a perception Correction before the utterance: the object changed
DECIDE: Final[Step] = 2  # decide on the cursor's (obj, word, particle), its attempt
REWARD: Final[Step] = 3  # the open turn's last decision is judged; the turn is closed
END: Final[Step] = 4  # the SessionEnd
UNDO: Final[Step] = 5  # the turn's Reward is taken back; the turn awaits a new one


class TurnCursor(msgspec.Struct, frozen=True):
    """Where a session is in the turn protocol (see the module docstring)."""

    phase: int = IDLE
    turn: int = 0
    obj: int = -1
    word: int = -1
    particle: int = -1
    attempt: int = -1
    ended: bool = False
    #: seq of the Reward that closed the turn, while it may be undone (-1: none)
    reward_seq: int = -1


#: The cursor before the first turn.
START: Final = TurnCursor()

_replace = msgspec.structs.replace

# --------------------------------------------------------------------------- rules

#: Why a turn input is refused.
Reason = Literal["has_perception", "awaits_reward", "no_perception", "has_utterance",
                 "not_open", "no_utterance", "judged", "no_decision", "no_reward",
                 "turn_begun"]
#: The turn inputs (a Correction by its target).
Kind = Literal["perception", "utterance", "perception_correction", "utterance_correction",
               "reward", "undo"]

_PERCEPTION: Final[tuple[Reason | None, ...]] = (None, "has_perception", "awaits_reward")
_UTTERANCE: Final[tuple[Reason | None, ...]] = ("no_perception", None, "has_utterance")
_PERCEPTION_CORRECTION: Final[tuple[Reason | None, ...]] = ("not_open", None, None)
_UTTERANCE_CORRECTION: Final[tuple[Reason | None, ...]] = ("not_open", "no_utterance", None)
_REWARD: Final[tuple[Reason | None, ...]] = ("judged", "no_decision", None)
#: (IDLE: only while the turn's reward may still be undone, see :func:`refused`)
_UNDO: Final[tuple[Reason | None, ...]] = (None, "turn_begun", "no_reward")

#: ``RULES[kind][phase]``: None if input ``kind`` may come in ``phase``, else why not.
#: An input of another turn than the cursor's finds no turn open (phase IDLE); a
#: Perception must be of the next turn.
RULES: Final[Mapping[Kind, tuple[Reason | None, ...]]] = {
    "perception": _PERCEPTION,
    "utterance": _UTTERANCE,
    "perception_correction": _PERCEPTION_CORRECTION,
    "utterance_correction": _UTTERANCE_CORRECTION,
    "reward": _REWARD,
    "undo": _UNDO,
}


def refusal(phase: int, kind: Kind) -> Reason | None:
    """Why input ``kind`` may not come in ``phase`` (None: it may).

    The end of the session is not a phase: check ``TurnCursor.ended`` as well. An undo
    also needs a reward that may still be undone: :func:`refused` checks both.
    """
    return RULES[kind][phase]


def refused(cursor: TurnCursor, kind: Kind) -> Reason | None:
    """Why input ``kind`` may not come at ``cursor`` (None: it may); ``ended`` aside."""
    reason = RULES[kind][cursor.phase]
    if reason is None and kind == "undo" and cursor.reward_seq < 0:
        return "no_reward"
    return reason


#: How a recording's refused input is described (``{turn}``: the cursor's turn).
_RECORDING_TEXT: Final[Mapping[Reason, str]] = {
    "has_perception": "turn {turn} is still open (no reward yet); correct the perception "
                      "with a Correction instead",
    "awaits_reward": "turn {turn} is still open (no reward yet); correct the perception "
                     "with a Correction instead",
    "no_perception": "no perception opened this turn",
    "has_utterance": "the turn already has an utterance; use a Correction",
    "not_open": "no open turn to correct",
    "no_utterance": "no utterance in this turn to correct",
    "judged": "no decision in this turn to reward",
    "no_decision": "no decision in this turn to reward",
    "no_reward": "no reward to undo (a reward can be undone once, before the next "
                 "perception)",
    "turn_begun": "the next turn has begun; a reward can only be undone before the next "
                  "perception",
}


def protocol_error(event: Event, message: str) -> ProtocolError:
    """A ProtocolError naming the event's kind, turn and seq."""
    kind = type(event).__struct_config__.tag
    return ProtocolError(f"{kind} at turn {event.turn} (seq {event.seq}): {message}")


def _refused(event: Event, reason: Reason, turn: int) -> ProtocolError:
    return protocol_error(event, _RECORDING_TEXT[reason].format(turn=turn))


def correction_fields(event: Correction) -> tuple[str | None, str | None, str | None]:
    """(object, word, particle) a correction sets, checked against its target."""
    if event.target == "perception":
        if event.object is None:
            raise protocol_error(event, "a perception correction must set 'object'")
        return event.object, None, None
    if event.word is None or event.particle is None:
        raise protocol_error(event, "an utterance correction must set 'word' and 'particle'")
    return None, event.word, event.particle


def _index(names: tuple[str, ...], name: str, check: Callable[[World, str], str],
           world: World) -> int:
    try:
        return names.index(name)
    except ValueError:
        check(world, name)  # raises a WorldError listing the known names
        raise  # pragma: no cover


# --------------------------------------------------------------------------- advance


def advance(cursor: TurnCursor, event: Event, world: World) -> tuple[TurnCursor, Step]:
    """The cursor after input ``event``, and what the event means.

    Raises ProtocolError for an input the protocol does not allow here (also: anything
    after the SessionEnd, a second SessionStart, a derived event), WorldError for a name
    ``world`` does not know. For DECIDE the new cursor holds the (corrected) object, word,
    particle and the decision's attempt; the caller makes the decision.
    """
    if cursor.ended:
        raise protocol_error(event, "the session has already ended")
    turn = cursor.turn
    if isinstance(event, Perception):
        reason = _PERCEPTION[cursor.phase]
        if reason is not None:
            raise _refused(event, reason, turn)
        if event.turn != turn + 1:
            raise protocol_error(event, f"expected turn {turn + 1}")
        try:
            obj = world.objects.index(event.object)
        except ValueError:
            check_object(world, event.object)  # raises a WorldError listing the known names
            raise  # pragma: no cover
        return TurnCursor(phase=PERCEIVED, turn=event.turn, obj=obj), OPEN
    phase = cursor.phase if event.turn == turn else IDLE
    if isinstance(event, Utterance):
        reason = _UTTERANCE[phase]
        if reason is not None:
            raise _refused(event, reason, turn)
        try:
            word = world.words.index(event.word)
            particle = world.particles.index(event.particle)
        except ValueError:
            check_word(world, event.word)  # raises a WorldError listing the known names
            check_particle(world, event.particle)
            raise  # pragma: no cover
        return TurnCursor(phase=DECIDED, turn=turn, obj=cursor.obj, word=word,
                          particle=particle, attempt=0), DECIDE
    if isinstance(event, Reward):
        reason = _REWARD[phase]
        if reason is not None:
            raise _refused(event, reason, turn)
        if event.judged_turn != event.turn:
            raise protocol_error(
                event, f"judges turn {event.judged_turn}; only the open turn "
                f"{turn} can be rewarded (no delayed rewards)")
        return _replace(cursor, phase=IDLE, reward_seq=event.seq), REWARD
    if isinstance(event, Undo):
        reason = refused(cursor, "undo") if event.turn == turn else (
            "no_reward" if event.turn > turn else "turn_begun")
        if reason is not None:
            raise _refused(event, reason, turn)
        if event.undone_seq != cursor.reward_seq:
            raise protocol_error(
                event, f"undoes seq {event.undone_seq}, but the reward of turn {turn} is "
                f"seq {cursor.reward_seq}")
        return _replace(cursor, phase=DECIDED, reward_seq=-1), UNDO
    if isinstance(event, Correction):
        rule = _PERCEPTION_CORRECTION if event.target == "perception" else _UTTERANCE_CORRECTION
        reason = rule[phase]
        if reason == "not_open":
            raise _refused(event, reason, turn)
        c_obj, c_word, c_particle = correction_fields(event)
        obj = cursor.obj if c_obj is None else _index(world.objects, c_obj, check_object, world)
        if reason is not None:
            raise _refused(event, reason, turn)
        if phase == PERCEIVED:
            return _replace(cursor, obj=obj), AMEND
        word = cursor.word if c_word is None else _index(world.words, c_word, check_word, world)
        particle = cursor.particle if c_particle is None else _index(
            world.particles, c_particle, check_particle, world)
        return TurnCursor(phase=DECIDED, turn=turn, obj=obj, word=word, particle=particle,
                          attempt=cursor.attempt + 1), DECIDE
    if isinstance(event, SessionEnd):
        return _replace(cursor, ended=True), END
    if isinstance(event, SessionStart):
        raise protocol_error(event, "a second session start inside a session")
    raise protocol_error(event, "a derived event is not an input of a learner")


def require_start(first: Event | None) -> SessionStart:
    """``first``, the first event of a stream, if it is a SessionStart; else ProtocolError."""
    if not isinstance(first, SessionStart):
        if first is None:
            raise ProtocolError("empty stream: a recording starts with a session start")
        raise ProtocolError(
            f"stream starts with a {type(first).__struct_config__.tag} at turn "
            f"{first.turn} (seq {first.seq}), not a session start")
    return first


# --------------------------------------------------------------------------- undone rewards


def without_undone(events: Iterable[Event]) -> Iterator[Event]:
    """``events`` without the rewards that were undone, their Undo events and the events
    derived from either (lazily, holding at most one reward's group).

    Every other event is kept as it is (seq included). The inputs that remain follow the
    turn protocol, and folding them gives the derived events of the original stream minus
    those of the undone rewards and of their Undo events. Only a stream whose Undo events
    each follow the group of the reward they undo (as :func:`advance` requires) is
    filtered exactly; an Undo elsewhere is kept.
    """
    held: list[Event] = []  # a Reward and the derived events after it, until the next input
    dropping = False  # inside an Undo's group: its derived events go too
    for e in events:
        if not is_input(e):
            if dropping:
                continue
            if held:
                held.append(e)
            else:
                yield e
            continue
        dropping = False
        if held:
            first = held[0]
            if isinstance(e, Undo) and e.undone_seq == first.seq:
                held.clear()
                dropping = True
                continue
            yield from held
            held.clear()
        if isinstance(e, Reward):
            held.append(e)
        else:
            yield e
    yield from held


def kept_rewards(events: Iterable[Event]) -> Iterator[Reward]:
    """The rewards of ``events`` that were not undone, in order."""
    for e in without_undone(events):
        if isinstance(e, Reward):
            yield e
