"""Vectorized teacher-forced re-reduction: one recording, P parameter sets at once.

The batch form of each of the paper's learners (``switching``, ``stepwise``) steps all P
parameter sets through one recording together. Every table carries the parameter axis
(internally ``(rows, actions, P)``, so that the row of a turn is one contiguous slice;
results are returned as ``(P, rows, actions)``), split flags and the memorization policy
are per parameter set. It is **teacher-forced** exactly as the scalar learners' forced
mode (MODEL.md, last section): the recording's choices are kept (stepwise: belief,
motion, speech; switching: process, speech, motion) and the draws are the recording's
seed's :func:`dalog.rng.uniform` draws, the same for every parameter set unless a seed
override is given. For every parameter set the derived numbers equal those of
``dalog.reduce.derive_with_report(events, params=..., forced=True)``: Q values and
probabilities (of every decision and after every reward), splits (turn, block, parent,
probability), the policy-change turn, divergences (turn, attempt, blocks) and the
switching recall check (recall probability, verified).

Purity and distribution. :func:`compile_recording` (events -> :class:`Program`) and
:func:`run` (:class:`Program`, :class:`ParamSets` -> :class:`BatchResult`) are pure
functions: no I/O, no clock, no global state, nothing mutated that the caller holds.
Program, ParamSets and BatchResult are frozen dataclasses of numpy arrays and plain
values (the World is a msgspec Struct), so they pickle. A distributed engine (Ray or
Dask, an optional extra for later) can therefore compile each file once, split the
parameter sets with :meth:`ParamSets.slice`, run :func:`run` on (program, chunk) tasks
anywhere, and concatenate the results by parameter set; nothing else is needed.

Decisions (where the scalar learners leave room):

* Parameters that may vary per parameter set: all of them (alpha, tau, q_init;
  switching: recall_threshold, memory_update; stepwise: split_threshold, split_init,
  consistency, memory_update). ``consistency`` does not change a forced run's numbers
  (the belief is kept), but it does change its *divergences*: under ``greedy`` the
  memory block's own choice is the argmax, not the draw (``Stepwise.divergences``).
* The scalar forced mode samples a hidden choice that the recorded decision does not
  show (a recording of another learner). The batch reducer refuses such a recording
  (ProtocolError): every recording a learner made itself, replays included, shows its
  hidden choices, and a sweep runs each file with its own learner.
* Probabilities agree with the scalar learner's to about one ulp, not bit for bit:
  numpy's ``exp`` and libm's ``math.exp`` differ in the last bit for a few per cent of
  arguments. Every operation is otherwise done in the scalar's order (``q + alpha *
  (r - q)``; softmax ``exp((q - max) / tau)`` summed left to right; sampling by
  sequential cumulative sums), so a discrete outcome (a split, a divergence, a recall
  verification) could only differ on a comparison within an ulp of its threshold.
* **Turns to criterion** (computed along the way, as keeping every turn's tables for
  10,000 parameter sets would not fit): per block with correct responses
  (:data:`dalog.analysis.CORRECT_RESPONSES`) and per particle, the condition at a
  rewarded turn is that every state of the particle in use (the particle's state while
  unsplit, else both ``_yes`` and ``_no``) gives its correct action a probability above
  ``threshold``; the particles in :data:`SPLIT_REQUIRED` (stepwise motion ``ka``: a
  question needs ``ka_yes`` -> nod *and* ``ka_no`` -> shake) meet it only once split.
  The criterion turn is the first rewarded turn from which the condition holds at every
  later rewarded turn (as ``dalog.analysis.turns_to_criterion``), -1 if never.
* Integer outcomes use -1 for "none" (split turn, policy-change turn, criterion turn).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final, Literal, cast, get_origin

import msgspec
import numpy as np
import numpy.typing as npt

from dalog.analysis import CORRECT_RESPONSES, DEFAULT_THRESHOLD
from dalog.errors import ParameterError
from dalog.events import (
    Correction,
    Decision,
    Event,
    ParamValue,
    Reward,
    SessionStart,
    Utterance,
    World,
    is_input,
)
from dalog.learners import get as get_learner
from dalog.learners.base import check_forced, forced_action, missing_forced
from dalog.learners.params import CommonParams, params_of
from dalog.learners.stepwise import CONSISTENCY, MOTION, pair_keys, recorded_belief, state_keys
from dalog.learners.switching import PROCESS, SPEECH
from dalog.protocol import (
    DECIDE,
    REWARD,
    START,
    TurnCursor,
    advance,
    protocol_error,
    require_start,
)
from dalog.rng import V1, uniforms_array

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
Bool = npt.NDArray[np.bool_]

LEARNERS: Final = ("switching", "stepwise")
#: Blocks whose draws a decision uses, per learner (Decision.blocks order).
DRAW_BLOCKS: Final[Mapping[str, tuple[str, ...]]] = {
    "switching": ("process", "speech"), "stepwise": ("memory", "motion", "speech")}
#: Blocks a divergence can name, in the scalar ``divergences`` order.
DIVERGENCE_BLOCKS: Final[Mapping[str, tuple[str, ...]]] = {
    "switching": ("process", "speech", "motion"), "stepwise": ("memory", "motion", "speech")}
#: Blocks that split (stepwise only), in StateSplit order.
SPLIT_BLOCKS: Final[Mapping[str, tuple[str, ...]]] = {
    "switching": (), "stepwise": ("motion", "speech")}
#: Blocks with a turns-to-criterion outcome, per learner.
CRITERION_BLOCKS: Final[Mapping[str, tuple[str, ...]]] = {
    "switching": ("process", "speech"), "stepwise": ("motion", "speech")}
#: (learner, block, particle) whose criterion needs the particle's state split.
SPLIT_REQUIRED: Final[frozenset[tuple[str, str, str]]] = frozenset(
    {("stepwise", "motion", "ka")})

_NOD: Final = 0
_SHAKE: Final = 1
_OTHER: Final = 2
_RECALL: Final = 1
_MEMORIZE: Final = 0


# --------------------------------------------------------------------------- parameters


def _fields(learner: str) -> dict[str, Any]:
    ptype = get_learner(learner).params_type
    return {f.name: f.type for f in msgspec.structs.fields(ptype)}


def _is_option(typ: Any) -> bool:
    return get_origin(typ) is Literal


@dataclass(frozen=True)
class ParamSets:
    """P parameter sets of one learner: one array of shape (P,) per parameter.

    Numbers are float64 arrays, options (``split_init``, ...) numpy string arrays. Every
    parameter of the learner must be present; each distinct value is validated as the
    scalar learner would (ParameterError naming it).
    """

    learner: str
    values: Mapping[str, npt.NDArray[Any]]

    def __post_init__(self) -> None:
        if self.learner not in LEARNERS:
            raise ParameterError(f"unknown learner '{self.learner}': the batch reducer "
                                 f"knows {', '.join(LEARNERS)}")
        fields = _fields(self.learner)
        missing = [k for k in fields if k not in self.values]
        extra = sorted(k for k in self.values if k not in fields)
        if extra:
            raise ParameterError(f"unknown parameter '{extra[0]}' for learner "
                                 f"'{self.learner}': valid names are {', '.join(fields)}")
        if missing:
            raise ParameterError(f"parameter sets of '{self.learner}' lack "
                                 f"{', '.join(missing)}")
        sizes = {np.shape(v) for v in self.values.values()}
        if len(sizes) != 1 or len(next(iter(sizes))) != 1:
            raise ParameterError("every parameter array must have the same shape (P,)")
        ptype = get_learner(self.learner).params_type
        fixed: dict[str, npt.NDArray[Any]] = {}
        for name, typ in fields.items():
            arr = np.asarray(self.values[name])
            arr = arr.astype(np.str_) if _is_option(typ) else arr.astype(np.float64)
            for v in np.unique(arr).tolist():
                params_of(ptype, {name: v})
            fixed[name] = arr
        object.__setattr__(self, "values", fixed)

    @property
    def size(self) -> int:
        """P, the number of parameter sets."""
        return int(next(iter(self.values.values())).shape[0])

    def floats(self, name: str) -> F64:
        return np.asarray(self.values[name], dtype=np.float64)

    def option_is(self, name: str, option: str) -> Bool:
        return np.asarray(self.values[name] == option, dtype=np.bool_)

    def row(self, j: int) -> dict[str, ParamValue]:
        """Parameter set ``j`` as a flat mapping (as ``SessionStart.params``)."""
        out: dict[str, ParamValue] = {}
        for k, v in self.values.items():
            x = v[j]
            out[k] = str(x) if v.dtype.kind == "U" else float(x)
        return out

    def slice(self, start: int, stop: int) -> ParamSets:
        """Parameter sets ``start`` to ``stop`` (for chunking over workers)."""
        return ParamSets(self.learner, {k: v[start:stop] for k, v in self.values.items()})

    @classmethod
    def from_dicts(cls, learner: str, rows: Sequence[Mapping[str, object]]) -> ParamSets:
        """One parameter set per mapping (missing names take the learner's defaults)."""
        ptype = get_learner(learner).params_type
        full = [params_of(ptype, dict(r)).to_dict() for r in rows]
        names = list(_fields(learner))
        return cls(learner, {k: np.array([r[k] for r in full]) for k in names})

    @classmethod
    def from_grid(cls, learner: str, base: Mapping[str, object],
                  grid: Mapping[str, Sequence[object]]) -> ParamSets:
        """Every combination of ``grid`` (the last name varies fastest) on ``base``.

        ``base`` (e.g. the recorded parameters) fills every name not in ``grid``.
        """
        ptype = get_learner(learner).params_type
        fields = _fields(learner)
        unknown = [k for k in grid if k not in fields]
        if unknown:
            raise ParameterError(f"learner '{learner}' has no parameter '{unknown[0]}': "
                                 f"valid names are {', '.join(fields)}")
        typed: dict[str, list[ParamValue]] = {}
        for name, vals in grid.items():
            typed[name] = [params_of(ptype, {name: v}).to_dict()[name] for v in vals]
        b = params_of(ptype, {k: v for k, v in base.items() if k not in grid}).to_dict()
        shape = tuple(len(v) for v in typed.values())
        size = math.prod(shape)
        values: dict[str, npt.NDArray[Any]] = {}
        axes = list(typed)
        for name in fields:
            if name in typed:
                ax = axes.index(name)
                arr = np.array(typed[name])
                idx = np.indices(shape).reshape(len(shape), -1)[ax] if shape else np.zeros(
                    1, np.int64)
                values[name] = arr[idx]
            else:
                values[name] = np.array([b[name]] * size)
        return cls(learner, values)


# --------------------------------------------------------------------------- program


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


class _Compiler:
    """Follows the turn protocol (:func:`dalog.protocol.advance`), recording the work."""

    def __init__(self, start: SessionStart) -> None:
        self.learner = start.learner
        self.world = start.world
        self.cursor = START
        self.decisions: list[tuple[int, int, int, int, int, int, int, int]] = []
        self.rewards: list[tuple[int, float, int]] = []
        self.ops: list[int] = []

    def step(self, event: Event, forced: Decision | None) -> None:
        cursor, step = advance(self.cursor, event, self.world)
        if step == DECIDE:
            self._decide(cast("Utterance | Correction", event), cursor, forced)
        elif step == REWARD:
            self.ops.append(-len(self.rewards) - 1)
            self.rewards.append((event.turn, float(cast("Reward", event).value),
                                 len(self.decisions) - 1))
        self.cursor = cursor

    def _decide(self, event: Utterance | Correction, cursor: TurnCursor,
                forced: Decision | None) -> None:
        world = self.world
        obj, word, particle = cursor.obj, cursor.word, cursor.particle
        if forced is None:
            raise missing_forced(event)
        check_forced(forced, event, world.objects[obj], world.words[word],
                     world.particles[particle])
        if self.learner == "stepwise":
            recorded = recorded_belief(forced, event)
            if recorded is not None:
                hidden = recorded
            else:
                raise protocol_error(
                    event, "the recorded decision shows no consistency belief; the batch "
                    "reducer needs the recording's own hidden choices")
            motion = forced_action(event, "motion", MOTION, forced.motion)
            speech = forced_action(event, "speech", SPEECH, forced.speech)
        else:
            bc = forced.blocks.get("process")
            if bc is None:
                raise protocol_error(
                    event, "the recorded decision shows no process; the batch reducer "
                    "needs the recording's own hidden choices")
            hidden = forced_action(event, "process", PROCESS, bc.action)
            speech = forced_action(event, "speech", SPEECH, forced.speech)
            motion = {"nod": _NOD, "shake": _SHAKE}.get(forced.motion, _OTHER)
        self.ops.append(len(self.decisions))
        self.decisions.append((event.turn, cursor.attempt, obj, word, particle, hidden, motion,
                               speech))


def compile_recording(events: Iterable[Event]) -> Program:
    """Compile a recorded stream (SessionStart, inputs, recorded decisions) for :func:`run`.

    Raises the errors a forced scalar re-reduction would raise on the same stream.
    """
    it = iter(events)
    first = require_start(next(it, None))
    learner = get_learner(first.learner)
    if first.learner not in LEARNERS:  # pragma: no cover - only these are registered
        raise ParameterError(f"the batch reducer does not know learner '{first.learner}'")
    params: CommonParams = params_of(learner.params_type, first.params)
    comp = _Compiler(first)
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


def draws(program: Program, seeds: Sequence[int]) -> F64:
    """The draws of every decision and draw block, shape ``(D, blocks, len(seeds))``."""
    blocks = DRAW_BLOCKS[program.learner]
    turns = program.turn.astype(np.uint64)
    if program.rng == V1:  # no vectorised form: one hash per distinct (turn, seed)
        out = np.empty((program.decisions, len(blocks), len(seeds)))
        cache: dict[int, F64] = {}
        for d, t in enumerate(program.turn.tolist()):
            row = cache.get(t)
            if row is None:
                row = cache[t] = uniforms_array(np.asarray(seeds, dtype=np.uint64),
                                                np.uint64(t), blocks, V1)
            out[d] = row
        return out
    got = uniforms_array(np.asarray(seeds, dtype=np.uint64)[None, :], turns[:, None],
                         blocks, program.rng)  # (blocks, D, seeds)
    return np.ascontiguousarray(got.transpose(1, 0, 2))


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class BatchHistory:
    """Per-decision and per-reward numbers (``history=True``; memory grows with D, R).

    ``decision_probabilities[block]``: (P, D, actions) of each draw block;
    ``decision_state[block]``: (P, D) row index (into ``BatchResult.states[block]``) of
    the state used; ``q_after``/``p_after[block]``: (P, R, rows, actions) after each
    reward; ``visible_after[block]``: (P, R, rows), the rows that reward's QSnapshot shows.
    """

    decision_probabilities: Mapping[str, F64]
    decision_state: Mapping[str, I64]
    q_after: Mapping[str, F64]
    p_after: Mapping[str, F64]
    visible_after: Mapping[str, Bool]


@dataclass(frozen=True)
class BatchResult:
    """What the batch reducer derived, for every parameter set (axis 0 = P).

    ``states``/``actions``: the row keys and actions of each block (stepwise motion and
    speech: the particles, then ``<particle>_yes``/``_no`` of each; stepwise memory:
    ``object_word``; switching memory: the objects with the words as actions).
    ``q``/``p``/``visible``: the final tables and the rows the last QSnapshot would show.
    ``divergence_bits`` (P, D): bit ``b`` set when block ``divergence_blocks[b]`` diverged
    on decision ``d`` (``divergent`` unpacks it to (P, D, blocks)); switching only:
    ``recall_probability`` (P, D, NaN after memorize) and ``verified`` (P, D) (stepwise:
    shape (P, 0)); ``split_turn``/``split_probability``
    (P, len(split_blocks), particles); ``policy_turn`` (P,); ``criterion_turn`` (P,
    len(criterion_blocks), particles) where ``criterion_defined``. -1 = none.
    """

    learner: str
    size: int
    particles: tuple[str, ...]
    states: Mapping[str, tuple[str, ...]]
    actions: Mapping[str, tuple[str, ...]]
    q: Mapping[str, F64]
    p: Mapping[str, F64]
    visible: Mapping[str, Bool]
    decision_turn: I64
    decision_attempt: I64
    divergence_blocks: tuple[str, ...]
    divergence_bits: npt.NDArray[np.uint8]
    recall_probability: F64
    verified: Bool
    split_blocks: tuple[str, ...]
    split_turn: I64
    split_probability: F64
    policy_turn: I64
    reward_turn: I64
    criterion_blocks: tuple[str, ...]
    criterion_turn: I64
    criterion_defined: Bool
    threshold: float
    history: BatchHistory | None = None

    @property
    def divergent(self) -> Bool:
        """(P, D, blocks): whether each block diverged on each decision."""
        bits = np.arange(len(self.divergence_blocks), dtype=np.uint8)
        return np.asarray((self.divergence_bits[:, :, None] >> bits) & 1, dtype=np.bool_)

    def divergence_count(self) -> I64:
        """Per parameter set, the decisions with at least one divergent block."""
        return np.asarray((self.divergence_bits != 0).sum(axis=1), dtype=np.int64)

    def first_divergence_turn(self) -> I64:
        """Per parameter set, the turn of the first divergent decision (-1: none)."""
        any_ = self.divergence_bits != 0
        if any_.shape[1] == 0:
            return np.full(self.size, -1, dtype=np.int64)
        first = self.decision_turn[np.argmax(any_, axis=1)]
        return np.asarray(np.where(any_.any(axis=1), first, -1), dtype=np.int64)

    def divergences(self, j: int) -> list[tuple[int, int, tuple[str, ...]]]:
        """Parameter set ``j``'s divergences as (turn, attempt, blocks), in order."""
        out = []
        bits = self.divergence_bits[j]
        for d in np.flatnonzero(bits).tolist():
            blocks = tuple(b for k, b in enumerate(self.divergence_blocks)
                           if int(bits[d]) >> k & 1)
            out.append((int(self.decision_turn[d]), int(self.decision_attempt[d]), blocks))
        return out

    def splits(self, j: int) -> list[tuple[int, str, str]]:
        """Parameter set ``j``'s splits as (turn, block, parent), in StateSplit order."""
        out = []
        for b, block in enumerate(self.split_blocks):
            for i, particle in enumerate(self.particles):
                t = int(self.split_turn[j, b, i])
                if t >= 0:
                    out.append((t, b, block, particle))
        return [(t, block, parent) for t, _, block, parent in sorted(out)]


# --------------------------------------------------------------------------- kernels


def _softmax(q: F64, tau: F64) -> F64:
    """Eq. (2) over axis 0 of ``q`` (actions, P), in the scalar learner's order."""
    m = np.maximum(q[0], q[1])
    for k in range(2, q.shape[0]):
        m = np.maximum(m, q[k])
    e: F64 = q - m
    e /= tau
    np.exp(e, out=e)
    s = e[0] + e[1]
    for k in range(2, e.shape[0]):
        s += e[k]
    e /= s
    return e


def _last_nonzero(p: F64) -> I64:
    return np.asarray(p.shape[0] - 1 - np.argmax(p[::-1] > 0.0, axis=0), dtype=np.int64)


def _own(p: F64, d: F64) -> I64:
    """The sampled action: the first whose cumulative probability exceeds the draw (the
    cumulative sums added left to right, as ``dalog.learners.base.sample``)."""
    cum = p[0]
    own = np.asarray(cum <= d, dtype=np.int64)
    for k in range(1, p.shape[0]):
        cum = cum + p[k]
        own += cum <= d
    over = own == p.shape[0]
    if over.any():  # rounding left the total below the draw: the last non-zero action
        own = np.where(over, _last_nonzero(p), own)
    return own


def _diverges(p: F64, d: F64, a: int) -> Bool:
    """Whether the sampled action under ``p`` and draw ``d`` is not ``a`` (as ``_own``)."""
    lo = p[0] if a > 0 else None
    for k in range(1, a):
        assert lo is not None
        lo = lo + p[k]
    hi = p[0] if lo is None else lo + p[a]
    same = d < hi
    if lo is not None:
        same &= lo <= d
    total = hi
    for k in range(a + 1, p.shape[0]):
        total = total + p[k]
    over = d >= total
    if over.any():  # rounding left the total below the draw: the last non-zero action
        same = np.where(over, _last_nonzero(p) == a, same)
    return np.asarray(~same, dtype=np.bool_)


def _argmax(p: F64) -> I64:
    return np.asarray(np.argmax(p, axis=0), dtype=np.int64)


def _correct_table(learner: str, block: str, keys: Sequence[str],
                   actions: Sequence[str]) -> list[int]:
    table = CORRECT_RESPONSES.get(learner, {}).get(block, {})
    out = []
    for k in keys:
        a = table.get(k, table.get("*"))
        out.append(actions.index(a) if a is not None and a in actions else -1)
    return out


class _Criterion:
    """Running turns-to-criterion of one block, per particle and parameter set."""

    def __init__(self, learner: str, block: str, particles: tuple[str, ...],
                 keys: Sequence[str], actions: Sequence[str], size: int,
                 threshold: float, splits: bool) -> None:
        n = len(particles)
        self.correct = _correct_table(learner, block, keys, actions)
        self.threshold = threshold
        self.n = n
        self.splits = splits
        self.required = [(learner, block, p) in SPLIT_REQUIRED for p in particles]
        defined = []
        for i in range(n):
            ok = self.required[i] or self.correct[i] >= 0
            if splits:
                ok = ok and self.correct[n + 2 * i] >= 0 and self.correct[n + 2 * i + 1] >= 0
            defined.append(ok)
        self.defined = np.array(defined, dtype=np.bool_)
        self.cond = np.zeros((n, size), dtype=np.bool_)
        self.since = np.full((n, size), -1, dtype=np.int64)

    def update(self, i: int, turn: int, p: F64, split: Bool | None, n_split: int) -> None:
        if not self.defined[i]:
            return
        th = self.threshold
        size = self.cond.shape[1]
        if self.required[i] or n_split == size:
            parent: Bool = np.zeros(size, dtype=np.bool_)
        else:
            parent = p[i, self.correct[i]] > th
        if split is None or n_split == 0:
            new = parent
        else:
            n = self.n
            kids = ((p[n + 2 * i, self.correct[n + 2 * i]] > th)
                    & (p[n + 2 * i + 1, self.correct[n + 2 * i + 1]] > th))
            new = kids if n_split == size else np.where(split, kids, parent)
        became = new & ~self.cond[i]
        if became.any():
            self.since[i][became] = turn
        self.cond[i] = new

    def result(self) -> I64:
        return np.asarray(np.where(self.cond, self.since, -1), dtype=np.int64)


class _SplitTable:
    """A stepwise motion/speech table for P sets: rows = particles, then their children."""

    def __init__(self, n: int, actions: int, q0: F64, tau: F64) -> None:
        size = q0.shape[0]
        self.n = n
        self.q = np.empty((3 * n, actions, size))
        self.q[:] = q0
        self.p = np.empty_like(self.q)
        self.p[:] = _softmax(np.broadcast_to(q0, (actions, size)).copy(), tau)
        self.p_zero = _softmax(np.zeros((actions, size)), tau)
        self.split = np.zeros((n, size), dtype=np.bool_)
        self.n_split = [0] * n
        self.size = size

    def mode(self, i: int) -> int:
        """0: particle ``i`` unsplit in every set; 2: split in every set; 1: mixed."""
        k = self.n_split[i]
        return 0 if k == 0 else 2 if k == self.size else 1

    def rows(self, i: int, belief: int) -> tuple[int, int]:
        return i, self.n + 2 * i + belief

    def get(self, t: F64, i: int, c: int, mode: int) -> F64:
        row: F64 = t[c] if mode == 2 else t[i]
        if mode == 1:
            row = np.where(self.split[i], t[c], t[i])
        return row

    def put(self, i: int, c: int, mode: int, q: F64, p: F64) -> None:
        if mode == 0:
            self.q[i] = q
            self.p[i] = p
        elif mode == 2:
            self.q[c] = q
            self.p[c] = p
        else:
            s = self.split[i]
            np.copyto(self.q[i], q, where=~s)
            np.copyto(self.p[i], p, where=~s)
            np.copyto(self.q[c], q, where=s)
            np.copyto(self.p[c], p, where=s)

    def do_split(self, i: int, det: Bool, q: F64, p: F64, zero: Bool) -> None:
        if zero.any():
            q = np.where(zero, 0.0, q)
            p = np.where(zero, self.p_zero, p)
        for c in (self.n + 2 * i, self.n + 2 * i + 1):
            np.copyto(self.q[c], q, where=det)
            np.copyto(self.p[c], p, where=det)
        self.split[i] |= det
        self.n_split[i] = int(self.split[i].sum())

    def visible(self) -> Bool:
        """(3n, P): the rows a QSnapshot shows (every particle, the split ones' children)."""
        v = np.zeros((3 * self.n, self.size), dtype=np.bool_)
        v[: self.n] = True
        v[self.n::2] = self.split
        v[self.n + 1::2] = self.split
        return v


def _bits(div: Bool) -> npt.NDArray[np.uint8]:
    """(D, blocks, P) flags -> (P, D) bit flags."""
    out = np.zeros(div.shape[::2], dtype=np.uint8)
    for b in range(div.shape[1]):
        out |= div[:, b].astype(np.uint8) << np.uint8(b)
    return np.ascontiguousarray(out.T)


def _to_p_first(x: npt.NDArray[Any]) -> npt.NDArray[Any]:
    """(..., P) -> (P, ...)."""
    return np.ascontiguousarray(np.moveaxis(x, -1, 0))


# --------------------------------------------------------------------------- runners


def _run_stepwise(prog: Program, ps: ParamSets, dr: F64, threshold: float,
                  history: bool) -> BatchResult:
    world = prog.world
    particles = world.particles
    n, n_words = len(particles), len(world.words)
    size = ps.size
    alpha, tau, q0 = ps.floats("alpha"), ps.floats("tau"), ps.floats("q_init")
    thr = ps.floats("split_threshold")
    zero = ps.option_is("split_init", "zero")
    greedy = ps.option_is("consistency", "greedy")
    any_greedy = bool(greedy.any())
    both = ps.option_is("memory_update", "both")
    any_both = bool(both.any())
    keys = state_keys(world)
    pairs = pair_keys(world)
    mem_q = np.empty((len(pairs), 2, size))
    mem_q[:] = q0
    mem_p = np.empty_like(mem_q)
    mem_p[:] = _softmax(np.broadcast_to(q0, (2, size)).copy(), tau)
    motion = _SplitTable(n, len(MOTION), q0, tau)
    speech = _SplitTable(n, len(SPEECH), q0, tau)
    tables = (motion, speech)
    n_dec, n_rew = prog.decisions, prog.rewards
    div = np.zeros((n_dec, 3, size), dtype=np.bool_)
    split_turn = np.full((2, n, size), -1, dtype=np.int64)
    split_prob = np.full((2, n, size), np.nan)
    rd = np.zeros(size, dtype=np.bool_)
    any_rd = False
    policy = np.full(size, -1, dtype=np.int64)
    crit = [_Criterion("stepwise", b, particles, keys, acts, size, threshold, True)
            for b, acts in (("motion", MOTION), ("speech", SPEECH))]
    if history:
        h_dp = {"memory": np.empty((n_dec, 2, size)), "motion": np.empty((n_dec, 3, size)),
                "speech": np.empty((n_dec, 2, size))}
        h_ds = {"memory": np.empty((n_dec, size), dtype=np.int64),
                "motion": np.empty((n_dec, size), dtype=np.int64),
                "speech": np.empty((n_dec, size), dtype=np.int64)}
        h_q = {"memory": np.empty((n_rew, *mem_q.shape)),
               "motion": np.empty((n_rew, *motion.q.shape)),
               "speech": np.empty((n_rew, *speech.q.shape))}
        h_p = {k: np.empty_like(v) for k, v in h_q.items()}
        h_v = {"memory": np.ones((n_rew, len(pairs), size), dtype=np.bool_),
               "motion": np.empty((n_rew, 3 * n, size), dtype=np.bool_),
               "speech": np.empty((n_rew, 3 * n, size), dtype=np.bool_)}
    obj_of, word_of = prog.obj.tolist(), prog.word.tolist()
    part_of, hid_of = prog.particle.tolist(), prog.hidden.tolist()
    mo_of, sp_of = prog.motion.tolist(), prog.speech.tolist()
    r_turn, r_val = prog.reward_turn.tolist(), prog.reward_value.tolist()
    # the open turn's last decision
    pair = i = belief = 0
    chosen: list[int] = [0, 0]
    rows: list[tuple[int, int, int]] = [(0, 0, 0), (0, 0, 0)]
    probs: list[F64] = [np.empty(0), np.empty(0)]
    for op in prog.ops:
        if op >= 0:
            d = op
            i, belief = part_of[d], hid_of[d]
            pair = obj_of[d] * n_words + word_of[d]
            chosen = [mo_of[d], sp_of[d]]
            mp = mem_p[pair]
            if any_greedy:
                div[d, 0] = np.where(greedy, _argmax(mp), _own(mp, dr[d, 0])) != belief
            else:
                div[d, 0] = _diverges(mp, dr[d, 0], belief)
            if history:
                h_dp["memory"][d] = mp
                h_ds["memory"][d] = pair
            for b, tab in enumerate(tables):
                pi, c = tab.rows(i, belief)
                mode = tab.mode(i)
                bp = tab.get(tab.p, pi, c, mode)
                a = chosen[b]
                div[d, 1 + b] = _diverges(bp, dr[d, 1 + b], a)
                probs[b] = bp[a].copy()
                rows[b] = (pi, c, mode)
                if history:
                    name = "motion" if b == 0 else "speech"
                    h_dp[name][d] = bp
                    h_ds[name][d] = np.where(tab.split[i], c, pi) if mode == 1 else (
                        c if mode == 2 else pi)
            continue
        k = -op - 1
        r, t = r_val[k], r_turn[k]
        for b, tab in enumerate(tables):
            pi, c, mode = rows[b]
            a = chosen[b]
            q = tab.get(tab.q, pi, c, mode)
            q = q.copy() if mode != 1 else q
            q[a] = q[a] + alpha * (r - q[a])
            p = _softmax(q, tau)
            tab.put(pi, c, mode, q, p)
            if r < 0 and mode != 2:
                det = probs[b] > thr
                if mode == 1:
                    det &= ~tab.split[i]
                if det.any():
                    tab.do_split(i, det, q, p, zero)
                    split_turn[b, i][det] = t
                    split_prob[b, i][det] = probs[b][det]
                    new = det & ~rd
                    if new.any():
                        policy[new] = t
                        rd |= new
                        any_rd = True
        # memorization policy (the new policy applies from the detecting turn on)
        row = mem_q[pair]
        c0, c1 = row[0], row[1]
        if not any_rd:
            row[0] = c0 + alpha * (1.0 - c0)
        else:
            r2 = -r if chosen[0] == _SHAKE else r
            up0 = c0 + alpha * (1.0 - c0)
            if r2 > 0:  # target consistent: everyone learns +1 on it
                new1 = np.where(rd & both, c1 + alpha * (-1.0 - c1), c1) if any_both else c1
                row[0] = up0
                row[1] = new1
            else:  # target inconsistent for the reward-driven sets
                down0 = np.where(both, c0 + alpha * (-1.0 - c0), c0) if any_both else c0
                new0 = np.where(rd, down0, up0)
                new1 = np.where(rd, c1 + alpha * (1.0 - c1), c1)
                row[0] = new0
                row[1] = new1
        mem_p[pair] = _softmax(row, tau)
        for b, tab in enumerate(tables):
            crit[b].update(i, t, tab.p, tab.split[i], tab.n_split[i])
        if history:
            h_q["memory"][k], h_p["memory"][k] = mem_q, mem_p
            for name, tab in (("motion", motion), ("speech", speech)):
                h_q[name][k], h_p[name][k] = tab.q, tab.p
                h_v[name][k] = tab.visible()
    hist = None
    if history:
        hist = BatchHistory(
            decision_probabilities={k: _to_p_first(v) for k, v in h_dp.items()},
            decision_state={k: _to_p_first(v) for k, v in h_ds.items()},
            q_after={k: _to_p_first(v) for k, v in h_q.items()},
            p_after={k: _to_p_first(v) for k, v in h_p.items()},
            visible_after={k: _to_p_first(v) for k, v in h_v.items()})
    return BatchResult(
        learner="stepwise", size=size, particles=particles,
        states={"memory": pairs, "motion": keys, "speech": keys},
        actions={"memory": CONSISTENCY, "motion": MOTION, "speech": SPEECH},
        q={"memory": _to_p_first(mem_q), "motion": _to_p_first(motion.q),
           "speech": _to_p_first(speech.q)},
        p={"memory": _to_p_first(mem_p), "motion": _to_p_first(motion.p),
           "speech": _to_p_first(speech.p)},
        visible={"memory": np.ones((size, len(pairs)), dtype=np.bool_),
                 "motion": _to_p_first(motion.visible()),
                 "speech": _to_p_first(speech.visible())},
        decision_turn=prog.turn, decision_attempt=prog.attempt,
        divergence_blocks=DIVERGENCE_BLOCKS["stepwise"], divergence_bits=_bits(div),
        recall_probability=np.zeros((size, 0)), verified=np.zeros((size, 0), dtype=np.bool_),
        split_blocks=SPLIT_BLOCKS["stepwise"], split_turn=_to_p_first(split_turn),
        split_probability=_to_p_first(split_prob), policy_turn=policy,
        reward_turn=prog.reward_turn, criterion_blocks=CRITERION_BLOCKS["stepwise"],
        criterion_turn=_to_p_first(np.stack([c.result() for c in crit])),
        criterion_defined=np.stack([c.defined for c in crit]), threshold=threshold,
        history=hist)


def _run_switching(prog: Program, ps: ParamSets, dr: F64, threshold: float,
                   history: bool) -> BatchResult:
    world = prog.world
    particles, objects, words = world.particles, world.objects, world.words
    n = len(particles)
    size = ps.size
    alpha, tau, q0 = ps.floats("alpha"), ps.floats("tau"), ps.floats("q_init")
    rthr = ps.floats("recall_threshold")
    always = ps.option_is("memory_update", "always")
    all_always = bool(always.all())

    def filled(rows: int, actions: int) -> tuple[F64, F64]:
        q = np.empty((rows, actions, size))
        q[:] = q0
        p = np.empty_like(q)
        p[:] = _softmax(np.broadcast_to(q0, (actions, size)).copy(), tau)
        return q, p

    proc_q, proc_p = filled(n, 2)
    sp_q, sp_p = filled(n, 2)
    mem_q, mem_p = filled(len(objects), len(words))
    n_dec, n_rew = prog.decisions, prog.rewards
    div = np.zeros((n_dec, 3, size), dtype=np.bool_)
    rp_all = np.full((n_dec, size), np.nan)
    ver_all = np.zeros((n_dec, size), dtype=np.bool_)
    crit = [_Criterion("switching", "process", particles, particles, PROCESS, size,
                       threshold, False),
            _Criterion("switching", "speech", particles, particles, SPEECH, size,
                       threshold, False)]
    if history:
        h_dp = {"process": np.empty((n_dec, 2, size)), "speech": np.empty((n_dec, 2, size))}
        h_ds = {"process": np.empty((n_dec, size), dtype=np.int64),
                "speech": np.empty((n_dec, size), dtype=np.int64)}
        h_q = {"process": np.empty((n_rew, *proc_q.shape)),
               "speech": np.empty((n_rew, *sp_q.shape)),
               "memory": np.empty((n_rew, *mem_q.shape))}
        h_p = {k: np.empty_like(v) for k, v in h_q.items()}
    obj_of, word_of = prog.obj.tolist(), prog.word.tolist()
    part_of, hid_of = prog.particle.tolist(), prog.hidden.tolist()
    mo_of, sp_of = prog.motion.tolist(), prog.speech.tolist()
    r_turn, r_val = prog.reward_turn.tolist(), prog.reward_value.tolist()
    i = o = w = proc = sp = mc = 0
    for op in prog.ops:
        if op >= 0:
            d = op
            i, o, w = part_of[d], obj_of[d], word_of[d]
            proc, sp, mc = hid_of[d], sp_of[d], mo_of[d]
            pp, spp = proc_p[i], sp_p[i]
            div[d, 0] = _diverges(pp, dr[d, 0], proc)
            div[d, 1] = _diverges(spp, dr[d, 1], sp)
            if proc == _RECALL:
                rp = mem_p[o, w]
                ver = rp > rthr
                rp_all[d] = rp
                ver_all[d] = ver
                div[d, 2] = np.where(ver, _NOD, _SHAKE) != mc
            else:
                div[d, 2] = mc != _NOD
            if history:
                h_dp["process"][d], h_dp["speech"][d] = pp, spp
                h_ds["process"][d] = i
                h_ds["speech"][d] = i
            continue
        k = -op - 1
        r, t = r_val[k], r_turn[k]
        for q_t, p_t, a in ((proc_q, proc_p, proc), (sp_q, sp_p, sp)):
            row = q_t[i]
            row[a] = row[a] + alpha * (r - row[a])
            p_t[i] = _softmax(row, tau)
        if all_always or proc == _MEMORIZE:
            row = mem_q[o]
            rm = -r if mc == _SHAKE else r
            row[w] = row[w] + alpha * (rm - row[w])
            mem_p[o] = _softmax(row, tau)
        else:
            rm = -r if mc == _SHAKE else r
            new = mem_q[o].copy()
            new[w] = new[w] + alpha * (rm - new[w])
            np.copyto(mem_q[o], new, where=always)
            np.copyto(mem_p[o], _softmax(new, tau), where=always)
        crit[0].update(i, t, proc_p, None, 0)
        crit[1].update(i, t, sp_p, None, 0)
        if history:
            h_q["process"][k], h_p["process"][k] = proc_q, proc_p
            h_q["speech"][k], h_p["speech"][k] = sp_q, sp_p
            h_q["memory"][k], h_p["memory"][k] = mem_q, mem_p
    hist = None
    if history:
        hist = BatchHistory(
            decision_probabilities={k: _to_p_first(v) for k, v in h_dp.items()},
            decision_state={k: _to_p_first(v) for k, v in h_ds.items()},
            q_after={k: _to_p_first(v) for k, v in h_q.items()},
            p_after={k: _to_p_first(v) for k, v in h_p.items()},
            visible_after={k: np.ones((size, n_rew, v.shape[1]), dtype=np.bool_)
                           for k, v in h_q.items()})
    return BatchResult(
        learner="switching", size=size, particles=particles,
        states={"process": particles, "speech": particles, "memory": objects},
        actions={"process": PROCESS, "speech": SPEECH, "memory": words},
        q={"process": _to_p_first(proc_q), "speech": _to_p_first(sp_q),
           "memory": _to_p_first(mem_q)},
        p={"process": _to_p_first(proc_p), "speech": _to_p_first(sp_p),
           "memory": _to_p_first(mem_p)},
        visible={"process": np.ones((size, n), dtype=np.bool_),
                 "speech": np.ones((size, n), dtype=np.bool_),
                 "memory": np.ones((size, len(objects)), dtype=np.bool_)},
        decision_turn=prog.turn, decision_attempt=prog.attempt,
        divergence_blocks=DIVERGENCE_BLOCKS["switching"], divergence_bits=_bits(div),
        recall_probability=_to_p_first(rp_all), verified=_to_p_first(ver_all),
        split_blocks=(), split_turn=np.full((size, 0, n), -1, dtype=np.int64),
        split_probability=np.full((size, 0, n), np.nan),
        policy_turn=np.full(size, -1, dtype=np.int64), reward_turn=prog.reward_turn,
        criterion_blocks=CRITERION_BLOCKS["switching"],
        criterion_turn=_to_p_first(np.stack([c.result() for c in crit])),
        criterion_defined=np.stack([c.defined for c in crit]), threshold=threshold,
        history=hist)


def run(program: Program, params: ParamSets, *, seed: int | Sequence[int] | None = None,
        threshold: float = DEFAULT_THRESHOLD, history: bool = False) -> BatchResult:
    """Step every parameter set of ``params`` through ``program`` (teacher-forced).

    ``seed``: None for the recording's seed, an int for another seed (the same draws for
    every set), or one seed per parameter set. ``threshold``: of turns to criterion.
    ``history``: also keep every decision's probabilities and every reward's tables.
    """
    if params.learner != program.learner:
        raise ParameterError(f"parameter sets of '{params.learner}' for a recording of "
                             f"'{program.learner}'")
    if not 0.0 < threshold < 1.0:
        raise ParameterError(f"criterion threshold {threshold!r} is out of range: allowed "
                             "(0, 1)")
    if seed is None:
        seeds: Sequence[int] = (program.seed,)
    elif isinstance(seed, int):
        seeds = (seed,)
    else:
        seeds = [int(s) for s in seed]
        if len(seeds) != params.size:
            raise ParameterError(f"{len(seeds)} seeds for {params.size} parameter sets")
    dr = draws(program, seeds)
    if program.learner == "stepwise":
        return _run_stepwise(program, params, dr, threshold, history)
    return _run_switching(program, params, dr, threshold, history)


def reduce_batch(events: Iterable[Event] | Program, params: ParamSets, *,
                 seed: int | Sequence[int] | None = None,
                 threshold: float = DEFAULT_THRESHOLD, history: bool = False
                 ) -> BatchResult:
    """:func:`compile_recording` (unless given a Program) then :func:`run`."""
    prog = events if isinstance(events, Program) else compile_recording(events)
    return run(prog, params, seed=seed, threshold=threshold, history=history)
