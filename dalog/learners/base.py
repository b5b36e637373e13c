"""What every learner is, and the machinery both of the paper's learners share.

A learner is a pure reducer over events::

    state = learner.init(start)                       # from the SessionStart
    state, derived = learner.step(state, event)       # for every input event after it

``step`` does no I/O, reads no clock and no global random state, and never mutates its
input state (states are frozen msgspec Structs holding only tuples, so they are hashable
and cannot be mutated in place). The only randomness is :func:`dalog.learners.rng.uniform`.

Shared decisions (where docs/MODEL.md is silent):

* Turn protocol (CONTRACTS.md) enforced by ``step`` through :func:`dalog.world.protocol.advance`,
  the one implementation every consumer of inputs shares: a refused input raises
  :class:`ProtocolError` (with turn and seq), a name the world does not know
  :class:`WorldError`. A Correction of the perception before the utterance only replaces
  the object (no Decision); after a Decision, a Correction yields a new Decision
  (``attempt + 1``, same draws).
* Sampling: the first action (in the block's action order) whose cumulative probability
  exceeds the draw; if rounding leaves the total below the draw, the last action with a
  non-zero probability.
* Undo (CONTRACTS.md): the state after a reward keeps the state before it
  (``TurnState.before_reward``, dropped when the next turn begins), so ``step`` on an Undo
  returns exactly that state, and its derived events are one QSnapshot per block of the
  restored tables (:meth:`Learner.snapshots`). No learner has to implement anything for
  it, and the reducer stays pure.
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
from collections.abc import Iterable, Mapping, Sequence
from typing import ClassVar, Generic, TypeVar

import msgspec

from dalog.errors import ProtocolError
from dalog.events import (
    ActionValue,
    Correction,
    Decision,
    DerivedEvent,
    Event,
    QSnapshot,
    Reward,
    SessionStart,
    Utterance,
    World,
)
from dalog.learners.params import CommonParams
from dalog.world.protocol import (
    DECIDE,
    OPEN,
    REWARD,
    START,
    UNDO,
    TurnCursor,
    advance,
    protocol_error,
)

Row = tuple[float, ...]
Table = tuple[Row, ...]

_replace = msgspec.structs.replace


def update(q: float, r: float, alpha: float) -> float:
    """Eq. (1): ``Q <- Q + alpha * (r - Q)``."""
    return q + alpha * (r - q)


def softmax(q: Sequence[float], tau: float) -> Row:
    """Eq. (2), computed stably (the maximum is subtracted before ``exp``)."""
    m = max(q)
    exp = math.exp
    e = [exp((x - m) / tau) for x in q]
    s = sum(e)
    return tuple([x / s for x in e])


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
        actions = self.actions
        p = softmax(row, tau)
        items = tuple(zip(actions, map(ActionValue, row, p), strict=True))
        q, ps, its = self.q, self.p, self.items
        j = i + 1
        return QTable(actions, (*q[:i], row, *q[j:]), (*ps[:i], p, *ps[j:]),
                      (*its[:i], items, *its[j:]))

    def with_learned(self, i: int, a: int, r: float, alpha: float, tau: float) -> QTable:
        """Eq. (1) on state row ``i``, action ``a``, with reward (or target) ``r``."""
        row = self.q[i]
        x = row[a]
        return self.with_row(i, (*row[:a], x + alpha * (r - x), *row[a + 1:]), tau)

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


class MissingForcedError(ProtocolError):
    """A forced replay's input has no recorded decision after it."""


def missing_forced(event: Event) -> ProtocolError:
    """The error of a forced replay whose input has no recorded decision after it."""
    err = protocol_error(event, "forced replay needs the recorded decision that followed "
                         "it, and the stream has none")
    return MissingForcedError(*err.args)


def forced_action(event: Event, block: str, actions: tuple[str, ...], action: str) -> int:
    """Index of a forced decision's ``action`` of ``block``; ProtocolError if unknown."""
    try:
        return actions.index(action)
    except ValueError:
        raise protocol_error(
            event, f"the forced decision's {block} action '{action}' is not one of "
            f"{', '.join(actions)}") from None


class TurnState(msgspec.Struct, frozen=True, kw_only=True):
    """What every learner state holds besides its tables: seed, world, and where the
    session is in the turn protocol (its :class:`~dalog.world.protocol.TurnCursor`)."""

    seed: int
    world: World
    cursor: TurnCursor = START
    #: The version of the draws (``SessionStart.rng``; :mod:`dalog.learners.rng`).
    rng: str = "dalog.rng.v2"
    #: The state before the last reward, while that reward may be undone (None: none).
    before_reward: TurnState | None = None


S = TypeVar("S", bound=TurnState)


class Learner(ABC, Generic[S]):
    """A learner: a name, a parameter type, and a pure reducer over events.

    ``step`` enforces the turn protocol (:func:`dalog.world.protocol.advance`) for every
    learner; a learner supplies ``init``, ``_decide`` (a Decision for the open turn's
    input) and ``_reward``.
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
        cursor, step = advance(state.cursor, event, state.world)
        if step == DECIDE:
            return self._decide(state, event, cursor, forced)  # type: ignore[arg-type]
        if step == REWARD:
            # state.before_reward is None here: OPEN and UNDO clear it, so a state holds
            # at most one earlier state (the one an Undo returns to)
            new, derived = self._reward(state, event, cursor)  # type: ignore[arg-type]
            return _replace(new, before_reward=state), derived
        if step == UNDO:
            restored: S = state.before_reward  # type: ignore[assignment]
            assert restored is not None  # advance() refuses an Undo without a reward
            return restored, self.snapshots(restored, event.seq, event.turn)
        if step == OPEN:
            return _replace(state, cursor=cursor, before_reward=None), ()
        return _replace(state, cursor=cursor), ()

    def snapshots(self, state: S, seq: int, turn: int) -> tuple[QSnapshot, ...]:
        """One QSnapshot per block (in :attr:`blocks` order, seq ``seq + 1``...) of the
        tables of ``state``, as a reward's snapshots show them."""
        out = []
        for i, block in enumerate(self.blocks):
            q, p = self.q_table(state, block), self.probabilities(state, block)
            out.append(QSnapshot(seq=seq + 1 + i, turn=turn, block=block, states={
                key: {a: ActionValue(q=v, p=p[key][a]) for a, v in row.items()}
                for key, row in q.items()}))
        return tuple(out)

    @abstractmethod
    def _decide(self, state: S, event: Utterance | Correction, cursor: TurnCursor,
                forced: Decision | None) -> tuple[S, tuple[DerivedEvent, ...]]:
        """The Decision on ``cursor``'s object, word and particle (its attempt); the new
        state holds ``cursor``."""

    @abstractmethod
    def _reward(self, state: S, event: Reward, cursor: TurnCursor
                ) -> tuple[S, tuple[DerivedEvent, ...]]:
        """Updates of the reward of the last decision; the new state holds ``cursor``."""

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
