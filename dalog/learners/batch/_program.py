"""A recording compiled for the batch reducer: its inputs and its kept choices.

:func:`compile_events` follows the turn protocol (:func:`dalog.world.protocol.advance`) over a
recorded stream and keeps, per decision, what the parameter sets share (turn, attempt,
object/word/particle, the recorded hidden choice, motion and speech); a learner's kernel
module says how its hidden choices are read (:data:`ReadChoices`). :func:`draws` gives the
draws of every decision, vectorised over seeds.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Final, cast

import numpy as np
import numpy.typing as npt

from dalog.events import (
    Correction,
    Decision,
    Event,
    ParamValue,
    Reward,
    SessionStart,
    Undo,
    Utterance,
    World,
    is_input,
)
from dalog.learners import get as get_learner
from dalog.learners.base import check_forced, missing_forced
from dalog.learners.params import CommonParams, params_of
from dalog.learners.rng import V1, uniforms_array
from dalog.world.protocol import (
    DECIDE,
    REWARD,
    START,
    TurnCursor,
    advance,
    protocol_error,
    require_start,
)

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

#: A kernel's reading of a recorded decision: (hidden, motion, speech) indices, or a
#: ProtocolError raised naming the input event.
ReadChoices = Callable[[Decision, "Utterance | Correction"], tuple[int, int, int]]


@dataclass(frozen=True)
class Program:
    """A recording compiled for the batch reducer: its inputs and its kept choices.

    Per decision ``d``: turn, attempt, object/word/particle indices into the world, the
    kept hidden choice (stepwise: belief 0 yes / 1 no; switching: process 0 memorize /
    1 recall), motion (stepwise: index into ``nod, shake, none``; switching: 0 nod,
    1 shake, 2 any other name) and speech. Per reward ``k``: turn, value and the decision
    it judges. ``ops`` is the order of work: ``d >= 0`` a decision, ``-k - 1`` reward k.
    """

    learner: str
    seed: int
    world: World
    params: dict[str, ParamValue]
    participant: str
    rng: str
    turn: I64
    attempt: I64
    obj: I64
    word: I64
    particle: I64
    hidden: I64
    motion: I64
    speech: I64
    reward_turn: I64
    reward_value: F64
    reward_decision: I64
    ops: tuple[int, ...]

    @property
    def decisions(self) -> int:
        return int(self.turn.shape[0])

    @property
    def rewards(self) -> int:
        return int(self.reward_turn.shape[0])

    def decision_table(self) -> I64:
        """(D, 8): turn, attempt, obj, word, particle, hidden, motion, speech."""
        return np.ascontiguousarray(np.stack(
            [self.turn, self.attempt, self.obj, self.word, self.particle, self.hidden,
             self.motion, self.speech], axis=1), dtype=np.int64)

    def turn_groups(self) -> list[tuple[int, int, int]]:
        """The work as (first decision, end of decisions, reward): each reward with the
        decisions since the previous one; trailing decisions have reward -1."""
        out: list[tuple[int, int, int]] = []
        start = 0
        for op in self.ops:
            if op < 0:
                k = -op - 1
                end = int(self.reward_decision[k]) + 1
                out.append((start, end, k))
                start = end
        if start < self.decisions:
            out.append((start, self.decisions, -1))
        return out

    def turn_group_table(self) -> I64:
        """:meth:`turn_groups` as an int64 array (G, 3)."""
        return np.array(self.turn_groups(), dtype=np.int64).reshape(-1, 3)




class _Compiler:
    """Follows the turn protocol (:func:`dalog.world.protocol.advance`), recording the work."""

    def __init__(self, start: SessionStart, read: ReadChoices) -> None:
        self.world = start.world
        self.read = read
        self.cursor = START
        self.decisions: list[tuple[int, int, int, int, int, int, int, int]] = []
        self.rewards: list[tuple[int, float, int]] = []
        self.ops: list[int] = []
        # the last reward (its seq and the cursor before it) while an Undo may take it back
        self.undoable: tuple[int, TurnCursor] | None = None

    def step(self, event: Event, forced: Decision | None) -> None:
        if isinstance(event, Undo):
            self._undo(event)
            return
        before = self.cursor
        cursor, step = advance(self.cursor, event, self.world)
        self.undoable = (event.seq, before) if step == REWARD else None
        if step == DECIDE:
            self._decide(cast("Utterance | Correction", event), cursor, forced)
        elif step == REWARD:
            self.ops.append(-len(self.rewards) - 1)
            self.rewards.append((event.turn, float(cast("Reward", event).value),
                                 len(self.decisions) - 1))
        self.cursor = cursor

    def _undo(self, event: Undo) -> None:
        """Take back the last reward (CONTRACTS.md): its op is dropped and the turn awaits
        a new reward, as if the reward had not come."""
        if self.cursor.ended:
            raise protocol_error(event, "the session has already ended")
        last = self.undoable
        if last is None or last[0] != event.undone_seq or event.turn != self.cursor.turn:
            raise protocol_error(
                event, f"undoes seq {event.undone_seq}, which is not the reward of the last "
                "turn (an undo follows its reward before the next perception)")
        self.ops.pop()
        self.rewards.pop()
        self.cursor = last[1]
        self.undoable = None

    def _decide(self, event: Utterance | Correction, cursor: TurnCursor,
                forced: Decision | None) -> None:
        world = self.world
        obj, word, particle = cursor.obj, cursor.word, cursor.particle
        if forced is None:
            raise missing_forced(event)
        check_forced(forced, event, world.objects[obj], world.words[word],
                     world.particles[particle])
        hidden, motion, speech = self.read(forced, event)
        self.ops.append(len(self.decisions))
        self.decisions.append((event.turn, cursor.attempt, obj, word, particle, hidden, motion,
                               speech))


def compile_events(events: Iterable[Event], read: Callable[[str], ReadChoices]) -> Program:
    """Compile a recorded stream (SessionStart, inputs, recorded decisions); ``read``
    gives the choice reader of the stream's learner. Raises the errors a forced scalar
    re-reduction would raise on the same stream."""
    it = iter(events)
    first = require_start(next(it, None))
    learner = get_learner(first.learner)
    reader = read(first.learner)
    params: CommonParams = params_of(learner.params_type, first.params)
    comp = _Compiler(first, reader)
    pending: Event | None = None
    recorded: Decision | None = None
    for ev in it:
        if is_input(ev):
            if pending is not None:
                comp.step(pending, recorded)
            pending, recorded = ev, None
        elif recorded is None and isinstance(ev, Decision):
            recorded = ev
    if pending is not None:
        comp.step(pending, recorded)
    d = np.array(comp.decisions, dtype=np.int64).reshape(-1, 8)
    r = comp.rewards
    return Program(
        learner=first.learner, seed=first.seed, world=first.world,
        params=params.to_dict(), participant=first.participant, rng=first.rng,
        turn=d[:, 0].copy(), attempt=d[:, 1].copy(), obj=d[:, 2].copy(),
        word=d[:, 3].copy(), particle=d[:, 4].copy(), hidden=d[:, 5].copy(),
        motion=d[:, 6].copy(), speech=d[:, 7].copy(),
        reward_turn=np.array([x[0] for x in r], dtype=np.int64),
        reward_value=np.array([x[1] for x in r], dtype=np.float64),
        reward_decision=np.array([x[2] for x in r], dtype=np.int64),
        ops=tuple(comp.ops))


def draws(program: Program, seeds: Sequence[int], blocks: Sequence[str], lo: int = 0,
          hi: int | None = None) -> F64:
    """The draws of decisions ``lo`` to ``hi`` (default: all) and of ``blocks``, shape
    ``(decisions, blocks, len(seeds))``."""
    turn = program.turn[lo:hi]
    if program.rng == V1:  # no vectorised form: one hash per distinct (turn, seed)
        out = np.empty((turn.shape[0], len(blocks), len(seeds)))
        cache: dict[int, F64] = {}
        for d, t in enumerate(turn.tolist()):
            row = cache.get(t)
            if row is None:
                row = cache[t] = uniforms_array(np.asarray(seeds, dtype=np.uint64),
                                                np.uint64(t), blocks, V1)
            out[d] = row
        return out
    got = uniforms_array(np.asarray(seeds, dtype=np.uint64)[None, :],
                         turn.astype(np.uint64)[:, None], blocks, program.rng)
    return np.ascontiguousarray(got.transpose(1, 0, 2))  # (decisions, blocks, seeds)


def padded(seeds: Sequence[int], width: int) -> Sequence[int]:
    """One shared seed as it is; one seed per set padded with the first to ``width``."""
    if len(seeds) <= 1:
        return seeds
    return [*seeds, *[seeds[0]] * (width - len(seeds))]


#: Bytes of draws a segment holds at most (one seed per set: decisions x blocks x sets).
DRAW_BUDGET: Final = 8 << 20
#: Most decisions in a segment (one seed shared by every set).
SEGMENT: Final = 1 << 16


def segments(program: Program, seeds: Sequence[int], blocks: Sequence[str],
             budget: int = DRAW_BUDGET) -> Iterator[tuple[I64, int, F64]]:
    """The program's turn groups (:meth:`Program.turn_group_table`) in consecutive
    segments, each with the draws of its decisions: (groups, first decision, draws of
    shape ``(decisions, blocks, len(seeds))``). A segment holds at most ``budget`` bytes
    of draws (and :data:`SEGMENT` decisions), so the draws' memory does not grow with the
    session; a group is never cut."""
    groups = program.turn_group_table()
    if groups.shape[0] == 0:
        yield groups, 0, np.empty((0, len(blocks), len(seeds)))
        return
    per = max(1, budget // (8 * max(1, len(blocks)) * len(seeds)))
    span = min(SEGMENT, per)
    g = 0
    while g < groups.shape[0]:
        lo = int(groups[g, 0])
        h = g + 1
        while h < groups.shape[0] and groups[h, 1] - lo <= span:
            h += 1
        hi = int(groups[h - 1, 1])
        yield groups[g:h], lo, draws(program, seeds, blocks, lo, hi)
        g = h
