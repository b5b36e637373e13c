"""Closed-loop simulation of many sessions at once: seeds x parameter sets, one persona.

:func:`simulate_batch` runs a persona's teacher and a learner for every (parameter set,
seed) in one vectorised numpy pass per turn, the teacher included: its schedule
(:mod:`dalog.teachers.schedule`) is computed for all seeds at once, its rule and
tightenings are array look-ups (:class:`~dalog.teachers._tightening.BatchJudge`), and the
learner's draws are :data:`dalog.learners.rng.LEARNER`'s counter-based numbers for every (seed,
turn), computed once per seed chunk and shared by every parameter set (and, through a
small cache, by every persona run on the same seeds). For every session the result is
what the scalar :func:`dalog.replication.simulate.simulate` gives for the same seed and parameters:
the same decisions and rewards, the same Q values (tests hold them equal).

Results are arrays with the parameter sets and the seeds first (``(P, S, ...)``,
:class:`ClosedLoopResult`). Work is cut into chunks of seeds and parameter sets so that
memory stays bounded (about :data:`CHUNK_CELLS` numbers per array).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from types import ModuleType
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from dalog.errors import ParameterError
from dalog.events import MAX_SAFE_INT, ParamValue, World
from dalog.learners import get as get_learner
from dalog.learners import rng
from dalog.learners.batch.params import ParamSets
from dalog.learners.stepwise import CONSISTENCY, MOTION, pair_keys, state_keys
from dalog.learners.switching import PROCESS, SPEECH
from dalog.teachers import _closed_stepwise as closed_stepwise
from dalog.teachers import _closed_switching as closed_switching
from dalog.teachers._loop import F64, Loop, softmax_table
from dalog.teachers._tightening import BatchJudge
from dalog.teachers.persona import Persona
from dalog.teachers.schedule import TEACHER_DRAWS, Schedule, schedule
from dalog.world import default_world

KERNELS: Final[Mapping[str, ModuleType]] = {"switching": closed_switching,
                                            "stepwise": closed_stepwise}
#: The learner of each of the paper's experiments.
EXPERIMENT_LEARNER: Final = {1: "switching", 2: "stepwise"}
#: Bound of a chunk: seeds x turns (teacher and draws) and sessions (learner tables).
CHUNK_CELLS: Final = 1 << 21
CHUNK_SESSIONS: Final = 1 << 17
#: The most sessions one call may simulate (a bound checked before any work).
MAX_SESSIONS: Final = 10**9


def learner_of(persona: Persona, learner: str | None = None) -> str:
    """``learner``, or the learner of the persona's experiment."""
    if learner is not None:
        get_learner(learner)
        if learner not in KERNELS:
            raise ParameterError(f"learner '{learner}' has no closed-loop kernel "
                                 f"(kernels: {', '.join(KERNELS)})")
        return learner
    if persona.experiment is None:
        raise ParameterError(f"persona '{persona.name}' names no experiment: give a learner")
    return EXPERIMENT_LEARNER[persona.experiment]


# --------------------------------------------------------------------------- parameters


def grid(learner: str, axes: Mapping[str, Sequence[ParamValue]],
         base: Mapping[str, object] | None = None) -> ParamSets:
    """Every combination of ``axes`` (the last varying fastest) over ``base`` (the
    defaults fill the rest)."""
    return ParamSets.from_grid(learner, base or {}, axes)


def per_session(ps: ParamSets, seeds: int, flags: Mapping[str, tuple[str, str]]
                ) -> dict[str, npt.NDArray[np.generic]]:
    """The kernel's parameters, each repeated for ``seeds`` seeds (N = P * S): numbers as
    they are, options as the boolean ``flags`` a kernel names."""
    out: dict[str, npt.NDArray[np.generic]] = {}
    for k, v in ps.values.items():
        if v.dtype.kind != "U":
            out[k] = np.repeat(v, seeds)
    for flag, (name, option) in flags.items():
        out[flag] = np.repeat(ps.option_is(name, option), seeds)
    return out


# --------------------------------------------------------------------------- draws


def check_seeds(seeds: npt.ArrayLike) -> npt.NDArray[np.uint64]:
    """``seeds`` as a 1-d uint64 array of integers in [0, 2**53); else ParameterError."""
    a = np.asarray(seeds)
    if a.ndim != 1 or a.size == 0:
        raise ParameterError("seeds must be a non-empty list of integers")
    if a.dtype.kind not in "iu":
        raise ParameterError(f"seeds must be integers, got {a.dtype}")
    if a.min() < 0 or a.max() > MAX_SAFE_INT:
        raise ParameterError("seeds must be in [0, 2**53)")
    return a.astype(np.uint64)


@lru_cache(maxsize=8)
def _draws(learner: str, seeds: bytes, turns: int) -> F64:
    s = np.frombuffer(seeds, dtype=np.uint64)
    out = rng.uniforms_array(s[:, None], np.arange(1, turns + 1, dtype=np.uint64)[None, :],
                             KERNELS[learner].DRAWS, rng.V2)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=64)
def _schedule(persona: Persona, world: World, seeds: bytes) -> Schedule:
    return schedule(persona, world, np.frombuffer(seeds, dtype=np.uint64))


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class ClosedLoopResult:
    """The sessions of one persona: ``arrays[name]`` has shape (P, S, ...).

    Names: ``q_<block>`` (final Q tables, rows as the learner's), ``q_<block>@<turn>`` (after
    a checkpoint turn's reward), ``tightened`` (first turn each tightening punished, -1),
    ``criterion`` ((P, S, blocks, particles): turns to criterion, -1 if not met at the end),
    ``trace_<what>`` ((P, S, T): per-turn choices and rewards); stepwise also
    ``split_<block>`` (final split flags per particle, and ``@<turn>``), ``split_turn``
    ((P, S, 2, particles), motion then speech; -1: none) and ``policy_turn``.
    """

    persona: Persona
    learner: str
    params: ParamSets
    seeds: npt.NDArray[np.uint64]
    world: World
    arrays: Mapping[str, npt.NDArray[Any]]

    def _at(self, name: str, at: int | None) -> npt.NDArray[Any]:
        if at is None or at >= self.persona.turns:
            return self.arrays[name]
        key = f"{name}@{at}"
        if key not in self.arrays:
            raise ParameterError(f"turn {at} is not a checkpoint of this run")
        return self.arrays[key]

    def probabilities(self, block: str, at: int | None = None) -> F64:
        """Eq. (2) of every row of ``block``'s table, (P, S, rows, actions)."""
        q = self._at(f"q_{block}", at)
        p, s = q.shape[:2]
        tau = np.repeat(self.params.values["tau"], s)
        return softmax_table(q.reshape(p * s, *q.shape[2:]), tau).reshape(q.shape)

    def rows(self, block: str) -> tuple[str, ...]:
        """The state keys of ``block``'s rows."""
        w = self.world
        if self.learner == "switching":
            return w.objects if block == "memory" else w.particles
        return pair_keys(w) if block == "memory" else state_keys(w)

    def actions(self, block: str) -> tuple[str, ...]:
        """The actions of ``block``'s columns."""
        if self.learner == "switching":
            return {"process": PROCESS, "speech": SPEECH}.get(block, self.world.words)
        return {"memory": CONSISTENCY, "motion": MOTION}.get(block, SPEECH)

    def prob(self, block: str, state: str, action: str, at: int | None = None) -> F64:
        """P(action | state) of ``block`` (P, S); a split parent keeps its frozen value."""
        rows, acts = self.rows(block), self.actions(block)
        return self.probabilities(block, at)[:, :, rows.index(state), acts.index(action)]

    def split(self, block: str, particle: str, at: int | None = None) -> npt.NDArray[np.bool_]:
        """Whether ``particle``'s state of ``block`` has split by ``at`` (P, S)."""
        flags = self._at(f"split_{block}", at)
        return np.asarray(flags[:, :, self.world.particles.index(particle)])

    def used(self, block: str, particle: str, belief: str, action: str,
             at: int | None = None) -> F64:
        """P(action) of the state an utterance with ``particle`` and ``belief`` (yes/no)
        uses: the child once split, else the particle's state (stepwise)."""
        child = self.prob(block, f"{particle}_{belief}", action, at)
        return np.where(self.split(block, particle, at), child,
                        self.prob(block, particle, action, at))


# --------------------------------------------------------------------------- running


def simulate_batch(persona: Persona, learner: str | None = None,
                   params: ParamSets | None = None, seeds: npt.ArrayLike = (0,), *,
                   world: World | None = None, checkpoints: Sequence[int] = (),
                   criteria: bool = False, threshold: float = 0.9,
                   trace: bool = False) -> ClosedLoopResult:
    """Every (parameter set, seed) session of ``persona`` with ``learner`` (default: the
    persona's experiment's) in one vectorised closed loop. ``params``: None for the
    defaults. ``checkpoints``: turns after whose reward the tables are kept;
    ``criteria``: turns to criterion (``threshold``); ``trace``: every turn's choices."""
    w = default_world() if world is None else world
    lrn = learner_of(persona, learner)
    ps = params if params is not None else ParamSets.from_dicts(lrn, [{}])
    if ps.learner != lrn:
        raise ParameterError(f"parameter sets of '{ps.learner}' given to learner '{lrn}'")
    s = check_seeds(seeds)
    if ps.size * len(s) > MAX_SESSIONS:
        raise ParameterError(f"{ps.size} parameter sets x {len(s)} seeds exceed "
                             f"{MAX_SESSIONS:,} sessions")
    kernel = KERNELS[lrn]
    turns = persona.turns
    keep = tuple(sorted({t for t in checkpoints if 1 <= t < turns}))
    seed_chunk = max(1, min(len(s), CHUNK_CELLS // turns))
    parts: list[list[dict[str, npt.NDArray[Any]]]] = []
    judge = BatchJudge.of(persona, w)
    for lo in range(0, len(s), seed_chunk):
        chunk = s[lo:lo + seed_chunk]
        key = chunk.tobytes()
        sched = _schedule(persona, w, key)
        draws = _draws(lrn, key, turns)
        noise = (TEACHER_DRAWS.uniforms_array(
            chunk[:, None], np.arange(1, turns + 1, dtype=np.uint64)[None, :],
            ("reward.noise",))[0] if persona.reward_noise > 0 else None)
        set_chunk = max(1, CHUNK_SESSIONS // len(chunk))
        row: list[dict[str, npt.NDArray[Any]]] = []
        for plo in range(0, ps.size, set_chunk):
            sub = ps.slice(plo, min(ps.size, plo + set_chunk))
            loop = Loop(schedule=sched, draws=draws, noise=noise,
                        reward_noise=persona.reward_noise, judge=judge,
                        params=per_session(sub, len(chunk), kernel.FLAGS), sets=sub.size,
                        world=w, checkpoints=keep, criteria=criteria, threshold=threshold,
                        trace=trace)
            out = kernel.run(loop)
            row.append({k: v.reshape(sub.size, len(chunk), *v.shape[1:])
                        for k, v in out.items()})
        parts.append(row)
    names = parts[0][0].keys()
    arrays = {k: np.concatenate([np.concatenate([r[k] for r in row], axis=0)
                                 for row in parts], axis=1) for k in names}
    return ClosedLoopResult(persona=persona, learner=lrn, params=ps, seeds=s, world=w,
                            arrays=arrays)


__all__ = ["EXPERIMENT_LEARNER", "KERNELS", "ClosedLoopResult", "ParamSets", "check_seeds",
           "grid", "learner_of", "per_session", "simulate_batch"]
