"""Vectorized teacher-forced re-reduction: one recording, P parameter sets at once.

The batch form of each of the paper's learners (``switching``, ``stepwise``) steps all P
parameter sets through one recording together. Every table carries the parameter axis
(internally ``(rows, actions, P)``, so that the row of a turn is one contiguous slice;
results are returned as ``(P, rows, actions)``), split flags and the memorization policy
are per parameter set. It is **teacher-forced** exactly as the scalar learners' forced
mode (docs/MODEL.md, "Re-reduction"): the recording's choices are kept (stepwise: belief,
motion, speech; switching: process, speech, motion) and the draws are the recording's
seed's :func:`dalog.learners.rng.uniform` draws, the same for every parameter set unless a seed
override is given. For every parameter set the derived numbers equal those of
``dalog.reduce.fold.derive_with_report(events, params=..., forced=True)``: Q values and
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
* **Turns to criterion** are computed along the way (keeping every turn's tables for
  10,000 parameter sets would not fit): see :mod:`.criterion`.
* Integer outcomes use -1 for "none" (split turn, policy-change turn, criterion turn).

Layout: one kernel module per learner (:mod:`.stepwise`, :mod:`.switching`: its recorded
choices and its run); shared once: :mod:`.params` (:class:`ParamSets`), :mod:`.program`
(:class:`Program`, the compiler, the draws), :mod:`.result` (:class:`BatchResult`,
:class:`BatchHistory`), :mod:`.numeric` (eqs. (1) and (2), sampling, divergence over P),
:mod:`.tables` (split tables), :mod:`.criterion` (turns to criterion). A new learner's
batch form is one module with a :class:`~.kernel.Kernel`, named in :data:`KERNELS`.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence
from typing import Final

from dalog.analysis import DEFAULT_THRESHOLD
from dalog.errors import ParameterError
from dalog.events import Event
from dalog.learners.batch import _stepwise, _switching
from dalog.learners.batch._criterion import SPLIT_REQUIRED
from dalog.learners.batch._kernel import Kernel
from dalog.learners.batch._program import F64, Program, ReadChoices, compile_events
from dalog.learners.batch._program import draws as _draws
from dalog.learners.batch._result import BatchHistory, BatchResult, concat
from dalog.learners.batch.params import LEARNERS, ParamSets

#: The kernel of every learner the batch reducer knows, in :data:`LEARNERS` order.
KERNELS: Final[Mapping[str, Kernel]] = {
    k.learner: k for k in (_switching.KERNEL, _stepwise.KERNEL)}
assert tuple(KERNELS) == LEARNERS
#: Blocks whose draws a decision uses, per learner (Decision.blocks order).
DRAW_BLOCKS: Final = {k: v.draw_blocks for k, v in KERNELS.items()}
#: Blocks a divergence can name, in the scalar ``divergences`` order.
DIVERGENCE_BLOCKS: Final = {k: v.divergence_blocks for k, v in KERNELS.items()}
#: Blocks that split (stepwise only), in StateSplit order.
SPLIT_BLOCKS: Final = {k: v.split_blocks for k, v in KERNELS.items()}
#: Blocks with a turns-to-criterion outcome, per learner.
CRITERION_BLOCKS: Final = {k: v.criterion_blocks for k, v in KERNELS.items()}


def kernel(learner: str) -> Kernel:
    """The batch kernel of ``learner``; ParameterError if it has none."""
    try:
        return KERNELS[learner]
    except KeyError:
        raise ParameterError(f"the batch reducer does not know learner '{learner}' "
                             f"(known: {', '.join(LEARNERS)})") from None


def _reader(learner: str) -> ReadChoices:
    return kernel(learner).read_choices


def compile_recording(events: Iterable[Event]) -> Program:
    """Compile a recorded stream (SessionStart, inputs, recorded decisions) for :func:`run`.

    Raises the errors a forced scalar re-reduction would raise on the same stream.
    """
    return compile_events(events, _reader)


def draws(program: Program, seeds: Sequence[int]) -> F64:
    """The draws of every decision and draw block, shape ``(D, blocks, len(seeds))``."""
    return _draws(program, seeds, DRAW_BLOCKS[program.learner])


#: Most parameter sets stepped together: a block's state (about 1.5 kB a set) stays in
#: a core's cache while each turn touches only its rows.
BLOCK: Final = 8192


def blocks(size: int, block: int = BLOCK) -> list[tuple[int, int]]:
    """``size`` parameter sets as consecutive (start, stop) blocks of at most ``block``
    sets, of sizes as even as possible (a function of ``size`` and ``block`` only)."""
    if size <= 0:
        return []
    count = -(-size // max(1, block))
    edges = [size * b // count for b in range(count + 1)]
    return list(itertools.pairwise(edges))


def run(program: Program, params: ParamSets, *, seed: int | Sequence[int] | None = None,
        threshold: float = DEFAULT_THRESHOLD, history: bool = False,
        decisions: bool = True, block: int = BLOCK) -> BatchResult:
    """Step every parameter set of ``params`` through ``program`` (teacher-forced).

    ``seed``: None for the recording's seed, an int for another seed (the same draws for
    every set), or one seed per parameter set. ``threshold``: of turns to criterion.
    ``history``: also keep every decision's probabilities and every reward's tables.
    ``decisions``: keep the per-decision divergences and recall checks (memory D x P);
    without, only their counts and first turns. Sets run in blocks of ``block``.
    """
    if params.learner != program.learner:
        raise ParameterError(f"parameter sets of '{params.learner}' for a recording of "
                             f"'{program.learner}'")
    if not 0.0 < threshold < 1.0:
        raise ParameterError(f"criterion threshold {threshold!r} is out of range: allowed "
                             "(0, 1)")
    per_set: list[int] | None = None
    if seed is None:
        shared: int = program.seed
    elif isinstance(seed, int):
        shared = seed
    else:
        per_set = [int(s) for s in seed]
        if len(per_set) != params.size:
            raise ParameterError(f"{len(per_set)} seeds for {params.size} parameter sets")
    k = kernel(program.learner)
    parts = []
    for start, stop in blocks(params.size, block):
        part = params.slice(start, stop) if (start, stop) != (0, params.size) else params
        seeds = (shared,) if per_set is None else per_set[start:stop]
        parts.append(k.run(program, part, seeds, threshold, history, decisions))
    if not parts:
        raise ParameterError("no parameter sets to run")
    return concat(parts)


def reduce_batch(events: Iterable[Event] | Program, params: ParamSets, *,
                 seed: int | Sequence[int] | None = None,
                 threshold: float = DEFAULT_THRESHOLD, history: bool = False,
                 decisions: bool = True) -> BatchResult:
    """:func:`compile_recording` (unless given a Program) then :func:`run`."""
    prog = events if isinstance(events, Program) else compile_recording(events)
    return run(prog, params, seed=seed, threshold=threshold, history=history,
               decisions=decisions)


__all__ = [
    "BLOCK",
    "CRITERION_BLOCKS",
    "DIVERGENCE_BLOCKS",
    "DRAW_BLOCKS",
    "KERNELS",
    "LEARNERS",
    "SPLIT_BLOCKS",
    "SPLIT_REQUIRED",
    "BatchHistory",
    "BatchResult",
    "Kernel",
    "ParamSets",
    "Program",
    "blocks",
    "compile_recording",
    "draws",
    "kernel",
    "reduce_batch",
    "run",
]
