"""What every closed-loop kernel shares: its inputs (:class:`Loop`) and the learners'
numerics over arrays of sessions, each computed in the scalar learners' order.

Sessions are the flat axis ``n = j * S + s`` (parameter set ``j`` of ``P``, seed ``s`` of
``S``); a per-seed array of the teacher or of the draws is repeated ``P`` times
(:meth:`Loop.per_session`). Tables are ``(N, rows, actions)``.

Numerics are the batch reducer's (:mod:`dalog.learners.batch.numeric`, on the rows
transposed to (actions, N)): eq. (2) and sampling in the scalar learners' order. numpy's
``exp`` may differ from ``math.exp`` in the last bit, so a probability may differ from the
scalar learner's by an ulp; a choice could differ only for a draw within an ulp of a
boundary (never seen).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from dalog.events import World
from dalog.learners.batch.numeric import sample, softmax
from dalog.teachers._tightening import BatchJudge, judge_batch
from dalog.teachers.schedule import Schedule

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
Bool = npt.NDArray[np.bool_]
Arrays = dict[str, npt.NDArray[np.generic]]
G = TypeVar("G", bound=np.generic)


@dataclass(frozen=True)
class Loop:
    """The inputs of one closed-loop pass: one persona, S seeds, P parameter sets."""

    schedule: Schedule  # (S, T)
    draws: F64  # the learner's draws (blocks, S, T), in the kernel's block order
    noise: F64 | None  # the teacher's reward-noise draws (S, T), if it has noise
    reward_noise: float
    judge: BatchJudge
    #: Per session (N,): float parameters, and options as boolean arrays.
    params: Mapping[str, npt.NDArray[np.generic]]
    sets: int  # P
    world: World
    checkpoints: tuple[int, ...]  # turns after whose reward the Q tables are kept
    criteria: bool
    threshold: float
    trace: bool

    @property
    def seeds(self) -> int:
        return int(self.schedule.particle.shape[0])

    @property
    def turns(self) -> int:
        return int(self.schedule.particle.shape[1])

    @property
    def sessions(self) -> int:
        return self.sets * self.seeds

    def per_session(self, per_seed: npt.NDArray[G]) -> npt.NDArray[G]:
        """A per-seed column (S,) repeated for every parameter set (N,)."""
        out: npt.NDArray[G] = np.tile(per_seed, self.sets)
        return out

    def floats(self, name: str) -> F64:
        return np.asarray(self.params[name], dtype=np.float64)

    def flag(self, name: str) -> Bool:
        return np.asarray(self.params[name], dtype=np.bool_)

    def reward(self, counts: I64, i: int, no: Bool, particle: I64, motion: I64,
               speech: I64) -> tuple[F64, Bool]:
        """The teacher's rewards for turn column ``i`` (and which tightening punished)."""
        r, hits = judge_batch(self.judge, counts, no, particle, motion, speech)
        if self.noise is not None and self.reward_noise > 0.0:
            flip = self.per_session(self.noise[:, i]) < self.reward_noise
            r = np.where(flip, -r, r)
        return r, hits


def softmax_rows(q: F64, tau: F64) -> F64:
    """Eq. (2) of every row of ``q`` (N, A) with per-session ``tau`` (N,), as (A, N)
    (:func:`dalog.learners.batch.numeric.softmax` over the transposed rows)."""
    return softmax(q.T, tau)


def softmax_table(q: F64, tau: F64) -> F64:
    """Eq. (2) of every row of every session's table (N, R, A), as (N, R, A)."""
    n, r, a = q.shape
    out: F64 = softmax(q.reshape(n * r, a).T, np.repeat(tau, r)).T.reshape(n, r, a)
    return out


def sample_rows(p: F64, draw: F64) -> I64:
    """The sampled action of each session from probabilities (A, N) and draws (N,)."""
    return sample(p, draw)


def learn(table: F64, ar: I64, row: I64, action: I64, target: F64, alpha: F64,
          where: Bool | None = None) -> None:
    """Eq. (1) in place: ``Q[n, row, action] += alpha * (target - Q)`` (only ``where``)."""
    q = table[ar, row, action]
    new = q + alpha * (target - q)
    table[ar, row, action] = new if where is None else np.where(where, new, q)


class Criterion:
    """Turns to criterion along the way: per (block, particle), the first turn from which
    the condition holds at every later turn (-1: it does not hold at the end)."""

    def __init__(self, sessions: int, cells: int) -> None:
        self.since = np.full((sessions, cells), -1, dtype=np.int64)

    def update(self, turn: int, holds: Bool) -> None:
        self.since = np.where(holds, np.where(self.since < 0, turn, self.since), -1)
