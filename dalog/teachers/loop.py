"""What every closed-loop kernel shares: its inputs (:class:`Loop`) and the learners'
numerics over arrays of sessions, each computed in the scalar learners' order.

Sessions are the flat axis ``n = j * S + s`` (parameter set ``j`` of ``P``, seed ``s`` of
``S``); a per-seed array of the teacher or of the draws is repeated ``P`` times
(:meth:`Loop.per_session`). Tables are ``(N, rows, actions)``.

Numerics (:func:`softmax_rows`, :func:`sample_rows`): eq. (2) exactly as
:func:`dalog.learners.base.softmax` (the row's maximum subtracted, ``exp((q - m) / tau)``,
the sum taken left to right) and the first action whose cumulative probability exceeds
the draw, as :func:`dalog.learners.base.sample` (if rounding leaves the total below the
draw, the last action with a non-zero probability). numpy's ``exp`` may differ from
``math.exp`` in the last bit, so a probability may differ from the scalar learner's by an
ulp; a choice could differ only for a draw within an ulp of a boundary (never seen).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from dalog.events import World
from dalog.teachers.schedule import Schedule
from dalog.teachers.tightening import BatchJudge, judge_batch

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
    """Eq. (2) of every row of ``q`` (N, A) with per-session ``tau`` (N,)."""
    m = q[:, 0]
    for a in range(1, q.shape[1]):  # faster than q.max(axis=1) on a few columns
        m = np.maximum(m, q[:, a])
    e = np.exp((q - m[:, None]) / tau[:, None])
    s = e[:, 0].copy()
    for a in range(1, q.shape[1]):
        s += e[:, a]
    out: F64 = e / s[:, None]
    return out


def softmax_table(q: F64, tau: F64) -> F64:
    """Eq. (2) of every row of every session's table (N, R, A)."""
    n, r, a = q.shape
    return softmax_rows(q.reshape(n * r, a), np.repeat(tau, r)).reshape(n, r, a)


def sample_rows(p: F64, draw: F64) -> I64:
    """Per row of ``p`` (N, A): the first action whose cumulative probability exceeds the
    row's draw; if none does, the last action with a non-zero probability."""
    n, a = p.shape
    choice = np.full(n, -1, dtype=np.int64)
    cum = np.zeros(n)
    for j in range(a):
        cum = cum + p[:, j]
        choice[(choice < 0) & (draw < cum)] = j
    left = choice < 0
    if left.any():
        for j in range(a - 1, -1, -1):
            pick = left & (p[:, j] > 0.0)
            choice[pick] = j
            left &= ~pick
        choice[left] = a - 1
    return choice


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
