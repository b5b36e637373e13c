"""The closed loop of the ``stepwise`` learner (Experiment 2) over arrays of sessions.

Per turn, for every session at once, the scalar learner's turn
(:mod:`dalog.learners.stepwise`) step for step: the consistency check (draw ``memory``,
or the argmax under ``consistency = greedy``) gives the belief; motion and speech choose
from the particle's state, or from ``<particle>_<belief>`` once that state has split; the
teacher rewards; motion and speech learn; scaffolding detection splits a punished
confident state (children copy the updated parent, or start at 0.0); the first detection
switches the memorization policy, which applies from that turn on.

Rows of the motion/speech tables follow :func:`dalog.learners.stepwise.state_keys`
(``P`` particles, then ``yes``/``no`` children per particle); memory rows are
:func:`~dalog.learners.stepwise.pair_keys`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Final

import numpy as np

from dalog.analysis import CORRECT_RESPONSES
from dalog.learners.stepwise import MOTION, SPEECH
from dalog.teachers._loop import (
    F64,
    I64,
    Arrays,
    Bool,
    Criterion,
    Loop,
    learn,
    sample_rows,
    softmax_rows,
    softmax_table,
)
from dalog.teachers.rules import SHAKE

DRAWS: Final = ("memory", "motion", "speech")
BLOCKS: Final = ("memory", "motion", "speech")
SPLIT_BLOCKS: Final = ("motion", "speech")
CRITERION_BLOCKS: Final = ("motion", "speech")
#: (block, particle) whose criterion needs the particle split (a question needs both).
SPLIT_REQUIRED: Final = frozenset({("motion", "ka")})
FLAGS: Final = {"zero_init": ("split_init", "zero"), "greedy": ("consistency", "greedy"),
                "both": ("memory_update", "both")}


def _detect(table: F64, split: Bool, ar: I64, row: I64, part: I64, prob: F64, r: F64,
            threshold: F64, zero: Bool, n_p: int) -> Bool:
    """Scaffolding detection of one block, in place; the sessions that split."""
    hit = (r < 0) & (prob > threshold) & (row < n_p)
    if hit.any():
        idx = np.flatnonzero(hit)
        p = part[idx]
        parent = np.where(zero[idx, None], 0.0, table[idx, p])
        table[idx, n_p + 2 * p] = parent
        table[idx, n_p + 2 * p + 1] = parent
        split[idx, p] = True
    return hit


def _criterion_cells(loop: Loop) -> list[tuple[int, int, int, int, int]]:
    """Per (block, particle): block index, particle index, and the correct action of the
    unsplit state, of the Yes-child and of the No-child
    (:data:`dalog.analysis.CORRECT_RESPONSES`)."""
    table = CORRECT_RESPONSES["stepwise"]
    cells = []
    for b, block in enumerate(CRITERION_BLOCKS):
        acts = MOTION if block == "motion" else SPEECH
        want = table[block]

        def right(key: str, acts: tuple[str, ...] = acts,
                  want: Mapping[str, str] = want) -> int:
            return acts.index(want.get(key, want.get("*", "")))

        for i, p in enumerate(loop.world.particles):
            cells.append((b, i, right(p), right(f"{p}_yes"), right(f"{p}_no")))
    return cells


def _holds(loop: Loop, tables: tuple[F64, F64], splits: tuple[Bool, Bool], tau: F64
           ) -> Bool:
    n_p = len(loop.world.particles)
    probs = [softmax_table(t, tau) for t in tables]
    cells = _criterion_cells(loop)
    out = np.empty((loop.sessions, len(cells)), dtype=np.bool_)
    for c, (b, i, unsplit, yes_a, no_a) in enumerate(cells):
        p, split = probs[b], splits[b][:, i]
        both = (p[:, n_p + 2 * i, yes_a] > loop.threshold) & (
            p[:, n_p + 2 * i + 1, no_a] > loop.threshold)
        alone = p[:, i, unsplit] > loop.threshold
        if (CRITERION_BLOCKS[b], loop.world.particles[i]) in SPLIT_REQUIRED:
            alone = np.zeros_like(alone)
        out[:, c] = np.where(split, both, alone)
    return out


def run(loop: Loop) -> Arrays:
    """Every session of ``loop`` to its end; arrays with the sessions first (N, ...)."""
    world = loop.world
    n, n_p, n_w = loop.sessions, len(world.particles), len(world.words)
    ar = np.arange(n)
    alpha, tau = loop.floats("alpha"), loop.floats("tau")
    q0, threshold = loop.floats("q_init"), loop.floats("split_threshold")
    zero, greedy, both = loop.flag("zero_init"), loop.flag("greedy"), loop.flag("both")
    qmem = np.repeat(q0, len(world.objects) * n_w * 2).reshape(n, -1, 2)
    qmo = np.repeat(q0, 3 * n_p * 3).reshape(n, 3 * n_p, 3)
    qsp = np.repeat(q0, 3 * n_p * 2).reshape(n, 3 * n_p, 2)
    msplit = np.zeros((n, n_p), dtype=np.bool_)
    ssplit = np.zeros((n, n_p), dtype=np.bool_)
    driven = np.zeros(n, dtype=np.bool_)
    split_turn = np.full((n, 2, n_p), -1, dtype=np.int64)
    policy_turn = np.full(n, -1, dtype=np.int64)
    counts = np.zeros((loop.judge.size, n), dtype=np.int64)
    tightened = np.full((n, loop.judge.size), -1, dtype=np.int64)
    out: Arrays = {}
    trace = {k: np.zeros((n, loop.turns), dtype=np.int8)
             for k in ("belief", "motion", "speech", "reward")} if loop.trace else {}
    crit = Criterion(n, 2 * n_p) if loop.criteria else None
    keep = set(loop.checkpoints)
    sched = loop.schedule
    for i in range(loop.turns):
        turn = i + 1
        part = loop.per_session(sched.particle[:, i])
        pair = loop.per_session(sched.object[:, i] * n_w + sched.word[:, i])
        no = loop.per_session(sched.no[:, i])
        pmem = softmax_rows(qmem[ar, pair], tau)
        sampled = sample_rows(pmem, loop.per_session(loop.draws[0, :, i]))
        belief = np.where(greedy, (pmem[1] > pmem[0]).astype(np.int64), sampled)
        mrow = np.where(msplit[ar, part], n_p + 2 * part + belief, part)
        srow = np.where(ssplit[ar, part], n_p + 2 * part + belief, part)
        pmo = softmax_rows(qmo[ar, mrow], tau)
        mo = sample_rows(pmo, loop.per_session(loop.draws[1, :, i]))
        psp = softmax_rows(qsp[ar, srow], tau)
        sp = sample_rows(psp, loop.per_session(loop.draws[2, :, i]))
        r, hits = loop.reward(counts, i, no, part, mo, sp)
        if hits.any():
            tightened[hits.T & (tightened < 0)] = turn
        learn(qmo, ar, mrow, mo, r, alpha)
        det_m = _detect(qmo, msplit, ar, mrow, part, pmo[mo, ar], r, threshold, zero, n_p)
        learn(qsp, ar, srow, sp, r, alpha)
        det_s = _detect(qsp, ssplit, ar, srow, part, psp[sp, ar], r, threshold, zero, n_p)
        for b, det in enumerate((det_m, det_s)):
            if det.any():
                split_turn[det, b, part[det]] = turn
        detected = det_m | det_s
        policy_turn[detected & ~driven] = turn
        driven |= detected
        # memorization: consistent (+1) before the policy change; after it the pair is
        # memorized as consistent if r' > 0, else inconsistent (r' = -r after a shake)
        r2 = np.where(mo == SHAKE, -r, r)
        target = np.where(driven & ~(r2 > 0), 1, 0)
        learn(qmem, ar, pair, target, np.ones(n), alpha)
        learn(qmem, ar, pair, 1 - target, -np.ones(n), alpha, where=driven & both)
        if loop.trace:
            for k, v in (("belief", belief), ("motion", mo), ("speech", sp), ("reward", r)):
                trace[k][:, i] = v
        if crit is not None:
            crit.update(turn, _holds(loop, (qmo, qsp), (msplit, ssplit), tau))
        if turn in keep:
            out |= {f"q_memory@{turn}": qmem.copy(), f"q_motion@{turn}": qmo.copy(),
                    f"q_speech@{turn}": qsp.copy(), f"split_motion@{turn}": msplit.copy(),
                    f"split_speech@{turn}": ssplit.copy()}
    out |= {"q_memory": qmem, "q_motion": qmo, "q_speech": qsp, "split_motion": msplit,
            "split_speech": ssplit, "split_turn": split_turn, "policy_turn": policy_turn,
            "tightened": tightened}
    out |= {f"trace_{k}": v for k, v in trace.items()}
    if crit is not None:
        out["criterion"] = crit.since.reshape(n, 2, n_p)
    return out
