"""What every learner is, and the machinery both of the paper's learners share.

A learner is a pure reducer over events::

    state = learner.init(start)                       # from the SessionStart
    state, derived = learner.step(state, event)       # for every input event after it

``step`` does no I/O, reads no clock and no global random state, and never mutates its
input state (states are frozen msgspec Structs holding only tuples, so they are hashable
and cannot be mutated in place). The only randomness is :func:`dalog.rng.uniform`.

Shared decisions (where MODEL.md is silent):

* Turn protocol enforced by ``step`` (CONTRACTS.md): a Perception opens turn ``t+1``
  after turn ``t`` was closed by its Reward; an Utterance needs the turn's Perception;
  a Reward needs the turn's Decision, with ``turn == judged_turn == the open turn``. A
  Correction of the perception before the utterance only replaces the object (no
  Decision); after a Decision, a Correction yields a new Decision (``attempt + 1``, same
  draws). A Correction of the utterance before there is one, a Correction in a closed
  turn, a second Utterance in a turn, events after a SessionEnd, a second SessionStart and
  derived events as input raise :class:`ProtocolError` (with turn and seq). Names the
  world does not know raise :class:`WorldError`.
* Sampling: the first action (in the block's action order) whose cumulative probability
  exceeds the draw; if rounding leaves the total below the draw, the last action with a
  non-zero probability.
* ``forced`` (teacher-forced mode) is only looked at by events that produce a Decision;
  elsewhere it is ignored. The forced decision must be of the same turn and name the same
  object, word and particle as the (corrected) input, else ProtocolError. Its draws are
  not copied: the Decision records ``uniform(seed, turn, block)`` of the state's seed,
  which equals the recorded draw whenever the seed is unchanged. A hidden choice the
  forced decision does not show (a recording of another learner) is sampled as usual.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import ClassVar, Final, Generic, TypeVar

import msgspec

from dalog.errors import ProtocolError
from dalog.events import (
    ActionValue,
    Correction,
    Decision,
    DerivedEvent,
    Event,
    Perception,
    Reward,
    SessionEnd,
    SessionStart,
    Utterance,
    World,
)
from dalog.learners.params import CommonParams
from dalog.world import check_object, check_particle, check_word

Row = tuple[float, ...]
Table = tuple[Row, ...]

# Turn phases held in a state.
IDLE: Final = 0  # no turn open (start, or the last turn was rewarded)
PERCEIVED: Final = 1  # the turn's perception arrived, no utterance yet
DECIDED: Final = 2  # a decision was made, waiting for the reward
ENDED: Final = 3  # the session end arrived


def update(q: float, r: float, alpha: float) -> float:
    """Eq. (1): ``Q <- Q + alpha * (r - Q)``."""
    return q + alpha * (r - q)


def softmax(q: Sequence[float], tau: float) -> Row:
    """Eq. (2), computed stably (the maximum is subtracted before ``exp``)."""
    m = max(q)
    e = [math.exp((x - m) / tau) for x in q]
    s = sum(e)
    return tuple(x / s for x in e)


def sample(p: Sequence[float], draw: float) -> int:
    """Index of the first action whose cumulative probability exceeds ``draw``."""
    cum = 0.0
    for i, x in enumerate(p):
        cum += x
        if draw < cum:
            return i
    for i in range(len(p) - 1, -1, -1):  # rounding left the total below the draw
        if p[i] > 0.0:
            return i
    return len(p) - 1


def argmax(p: Sequence[float]) -> int:
    """Index of the largest value; ties go to the first."""
    best = 0
    for i in range(1, len(p)):
        if p[i] > p[best]:
            best = i
    return best


def replace_at(row: Row, j: int, value: float) -> Row:
    """``row`` with entry ``j`` replaced."""
    return (*row[:j], value, *row[j + 1:])


AVRow = tuple[tuple[str, ActionValue], ...]


class QTable(msgspec.Struct, frozen=True):
    """One block's Q values, their softmax, and each row as (action, ActionValue) items.

    Immutable: every change makes a new table sharing the unchanged rows. The items
    rows let each QSnapshot reuse the (immutable) ActionValue objects of unchanged rows
    instead of building them again on every reward (a snapshot is ``dict(items)`` per
    state: fresh dicts, shared values).
    """

    actions: tuple[str, ...]
    q: Table
    p: Table
    items: tuple[AVRow, ...]

    @staticmethod
    def filled(n_rows: int, actions: tuple[str, ...], q0: float, tau: float) -> QTable:
        """``n_rows`` rows, every Q at ``q0``."""
        row = (q0,) * len(actions)
        p = softmax(row, tau)
        items = tuple(zip(actions, (ActionValue(q=q0, p=x) for x in p), strict=True))
        return QTable(actions=actions, q=(row,) * n_rows, p=(p,) * n_rows,
                      items=(items,) * n_rows)

    def with_row(self, i: int, row: Row, tau: float) -> QTable:
        """Row ``i`` set to the Q values ``row`` (probabilities follow)."""
        p = softmax(row, tau)
        items = tuple(zip(self.actions, map(_action_value, row, p), strict=True))
        return QTable(actions=self.actions,
                      q=(*self.q[:i], row, *self.q[i + 1:]),
                      p=(*self.p[:i], p, *self.p[i + 1:]),
                      items=(*self.items[:i], items, *self.items[i + 1:]))

    def with_learned(self, i: int, a: int, r: float, alpha: float, tau: float) -> QTable:
        """Eq. (1) on state row ``i``, action ``a``, with reward (or target) ``r``."""
        row = self.q[i]
        return self.with_row(i, replace_at(row, a, update(row[a], r, alpha)), tau)

    def with_copies(self, src: int, dst: Sequence[int]) -> QTable:
        """Rows ``dst`` set to copies of row ``src``."""
        q, p, items = list(self.q), list(self.p), list(self.items)
        for j in dst:
            q[j], p[j], items[j] = q[src], p[src], items[src]
        return QTable(actions=self.actions, q=tuple(q), p=tuple(p), items=tuple(items))

    def snapshot(self, keys: Sequence[str], rows: Iterable[int]
                 ) -> dict[str, dict[str, ActionValue]]:
        """The ``QSnapshot.states`` mapping of ``rows``."""
        items = self.items
        return {keys[i]: dict(items[i]) for i in rows}

    def as_dict(self, keys: Sequence[str], rows: Iterable[int], probabilities: bool = False
                ) -> dict[str, dict[str, float]]:
        """Q values (or probabilities) of ``rows`` as nested plain dicts."""
        t = self.p if probabilities else self.q
        return {keys[i]: dict(zip(self.actions, t[i], strict=True)) for i in rows}


def _action_value(q: float, p: float) -> ActionValue:
    return ActionValue(q=q, p=p)


def protocol_error(event: Event, message: str) -> ProtocolError:
    """A ProtocolError naming the event's kind, turn and seq."""
    kind = type(event).__struct_config__.tag
    return ProtocolError(f"{kind} at turn {event.turn} (seq {event.seq}): {message}")


def check_forced(forced: Decision, event: Event, obj: str, word: str, particle: str) -> None:
    """Raise ProtocolError unless ``forced`` belongs to this turn and input."""
    if forced.turn != event.turn:
        raise protocol_error(
            event, f"the forced decision is of turn {forced.turn}, not of this turn")
    got = (forced.object, forced.word, forced.particle)
    if got != (obj, word, particle):
        raise protocol_error(
            event,
            f"the forced decision answers (object, word, particle) = {got}, "
            f"but the input is {(obj, word, particle)}")


def forced_action(event: Event, block: str, actions: tuple[str, ...], action: str) -> int:
    """Index of a forced decision's ``action`` of ``block``; ProtocolError if unknown."""
    try:
        return actions.index(action)
    except ValueError:
        raise protocol_error(
            event, f"the forced decision's {block} action '{action}' is not one of "
            f"{', '.join(actions)}") from None


def correction_fields(event: Correction) -> tuple[str | None, str | None, str | None]:
    """(object, word, particle) a correction sets, checked against its target."""
    if event.target == "perception":
        if event.object is None:
            raise protocol_error(event, "a perception correction must set 'object'")
        return event.object, None, None
    if event.word is None or event.particle is None:
        raise protocol_error(event, "an utterance correction must set 'word' and 'particle'")
    return None, event.word, event.particle


class TurnState(msgspec.Struct, frozen=True, kw_only=True):
    """What every learner state holds besides its tables: seed, world, the open turn.

    ``obj``/``word``/``particle`` are indices into the world's names (-1: not yet known);
    ``attempt`` is the attempt number of the turn's last decision.
    """

    seed: int
    world: World
    phase: int = IDLE
    turn: int = 0
    obj: int = -1
    word: int = -1
    particle: int = -1
    attempt: int = -1


S = TypeVar("S", bound=TurnState)


def _index(names: tuple[str, ...], name: str, check: Callable[[World, str], str],
           world: World) -> int:
    try:
        return names.index(name)
    except ValueError:
        check(world, name)  # raises a WorldError listing the known names
        raise  # pragma: no cover


class Learner(ABC, Generic[S]):
    """A learner: a name, a parameter type, and a pure reducer over events.

    ``step`` enforces the turn protocol here, once for every learner; a learner supplies
    ``init``, ``_decide`` (a Decision for the open turn's input) and ``_reward``.
    """

    name: ClassVar[str]
    params_type: ClassVar[type[CommonParams]]
    #: Sampled blocks in Decision order, and every block in QSnapshot order.
    decision_blocks: ClassVar[tuple[str, ...]]
    blocks: ClassVar[tuple[str, ...]]

    @abstractmethod
    def init(self, start: SessionStart) -> S:
        """The state before the first turn: params from ``start.params``, seed, world."""

    def step(self, state: S, event: Event, forced: Decision | None = None
             ) -> tuple[S, tuple[DerivedEvent, ...]]:
        """The new state and the events derived from ``event`` (seq ``event.seq + 1``...).

        ``forced``: teacher-forced mode; the recorded decision whose choices are kept.
        """
        phase = state.phase
        if phase == ENDED:
            raise protocol_error(event, "the session has already ended")
        world = state.world
        if isinstance(event, Perception):
            if phase != IDLE:
                raise protocol_error(
                    event, f"turn {state.turn} is still open (no reward yet); "
                    "correct the perception with a Correction instead")
            if event.turn != state.turn + 1:
                raise protocol_error(event, f"expected turn {state.turn + 1}")
            obj = _index(world.objects, event.object, check_object, world)
            return msgspec.structs.replace(
                state, phase=PERCEIVED, turn=event.turn, obj=obj, word=-1, particle=-1,
                attempt=-1), ()
        if isinstance(event, Utterance):
            if phase != PERCEIVED or event.turn != state.turn:
                if phase == DECIDED and event.turn == state.turn:
                    raise protocol_error(
                        event, "the turn already has an utterance; use a Correction")
                raise protocol_error(event, "no perception opened this turn")
            word = _index(world.words, event.word, check_word, world)
            particle = _index(world.particles, event.particle, check_particle, world)
            return self._decide(state, event, state.obj, word, particle, 0, forced)
        if isinstance(event, Reward):
            if phase != DECIDED or event.turn != state.turn:
                raise protocol_error(event, "no decision in this turn to reward")
            if event.judged_turn != event.turn:
                raise protocol_error(
                    event, f"judges turn {event.judged_turn}; only the open turn "
                    f"{state.turn} can be rewarded (no delayed rewards)")
            return self._reward(state, event)
        if isinstance(event, Correction):
            if phase == IDLE or event.turn != state.turn:
                raise protocol_error(event, "no open turn to correct")
            c_obj, c_word, c_particle = correction_fields(event)
            obj = state.obj if c_obj is None else _index(
                world.objects, c_obj, check_object, world)
            if phase == PERCEIVED:
                if c_obj is None:
                    raise protocol_error(event, "no utterance in this turn to correct")
                return msgspec.structs.replace(state, obj=obj), ()
            word = state.word if c_word is None else _index(
                world.words, c_word, check_word, world)
            particle = state.particle if c_particle is None else _index(
                world.particles, c_particle, check_particle, world)
            return self._decide(state, event, obj, word, particle, state.attempt + 1, forced)
        if isinstance(event, SessionEnd):
            return msgspec.structs.replace(state, phase=ENDED), ()
        if isinstance(event, SessionStart):
            raise protocol_error(event, "a second session start inside a session")
        raise protocol_error(event, "a derived event is not an input of a learner")

    @abstractmethod
    def _decide(self, state: S, event: Utterance | Correction, obj: int, word: int,
                particle: int, attempt: int, forced: Decision | None
                ) -> tuple[S, tuple[DerivedEvent, ...]]:
        """The Decision for the open turn (phase becomes DECIDED)."""

    @abstractmethod
    def _reward(self, state: S, event: Reward) -> tuple[S, tuple[DerivedEvent, ...]]:
        """Updates of the reward (phase becomes IDLE)."""

    @abstractmethod
    def divergences(self, decision: Decision, params: CommonParams | None = None
                    ) -> tuple[str, ...]:
        """Blocks whose own draw (under ``decision``'s probabilities) would have chosen
        another action than the recorded one. ``params`` (default: the learner's
        defaults) only matters where a parameter changes how a block chooses."""

    @abstractmethod
    def q_table(self, state: S, block: str) -> dict[str, dict[str, float]]:
        """Q values of the states of ``block`` in use (what a QSnapshot would show)."""

    @abstractmethod
    def with_q(self, state: S, block: str, key: str, values: Mapping[str, float]) -> S:
        """A copy of ``state`` with some Q values of state ``key`` of ``block`` set
        (probabilities follow). For tests and what-if analyses."""

    @abstractmethod
    def probabilities(self, state: S, block: str) -> dict[str, dict[str, float]]:
        """Selection probabilities of the states of ``block`` in use (eq. (2))."""

    @abstractmethod
    def actions_of(self, state: S, block: str) -> tuple[str, ...]:
        """Actions of ``block`` in their sampling order."""

    @abstractmethod
    def params_of(self, state: S) -> CommonParams:
        """The parameters held in ``state``."""


def block_divergence(decision: Decision, block: str, actions: tuple[str, ...],
                     greedy: bool = False) -> bool:
    """True when ``block``'s own choice under the decision's probabilities and draw
    (or its argmax, ``greedy``) differs from the recorded action."""
    bc = decision.blocks.get(block)
    if bc is None:
        return False
    try:
        probs = [bc.probabilities[a] for a in actions]
    except KeyError as exc:
        raise ProtocolError(
            f"decision at turn {decision.turn} (seq {decision.seq}): block '{block}' has "
            f"no probability for action {exc}") from None
    own = argmax(probs) if greedy else sample(probs, bc.draw)
    return actions[own] != bc.action
