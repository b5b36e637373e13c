"""The closed loop of the ``switching`` learner (Experiment 1) over arrays of sessions.

Per turn, for every session at once: the teacher's utterance (the schedule's column), the
process and speech choices by eq. (2) on the learner's draws ``process`` and ``speech``,
recall & comparison against ``recall_threshold``, the teacher's reward (rule and
tightenings), and eq. (1) on process, speech and memory (reversed after a shake; only after
memorize under ``memory_update = memorize_only``) -- the scalar learner's turn
(:mod:`dalog.learners.switching`) step for step. Recognition errors are not simulated
here: the operator corrects them before the reward and the learner's state after a turn
does not depend on the first, wrong decision.
"""

from __future__ import annotations

from typing import Final

import numpy as np

from dalog.analysis import CORRECT_RESPONSES
from dalog.learners.switching import PROCESS, SPEECH
from dalog.teachers._loop import (
    Arrays,
    Criterion,
    Loop,
    learn,
    sample_rows,
    softmax_rows,
    softmax_table,
)
from dalog.teachers.rules import NOD, SHAKE

#: The learner's draws the kernel reads, in this order.
DRAWS: Final = ("process", "speech")
BLOCKS: Final = ("process", "speech", "memory")
CRITERION_BLOCKS: Final = ("process", "speech")
_MEMORIZE: Final = 0
_RECALL: Final = 1
#: Options of the kernel's boolean flags: flag name -> (parameter, option meaning True).
FLAGS: Final = {"memorize_only": ("memory_update", "memorize_only")}


def _correct(loop: Loop) -> tuple[np.ndarray, np.ndarray]:
    table = CORRECT_RESPONSES["switching"]
    proc = [PROCESS.index(table["process"][p]) for p in loop.world.particles]
    speech = [SPEECH.index(table["speech"].get(p, table["speech"]["*"]))
              for p in loop.world.particles]
    return np.asarray(proc), np.asarray(speech)


def run(loop: Loop) -> Arrays:
    """Every session of ``loop`` to its end; arrays with the sessions first (N, ...)."""
    world = loop.world
    n, n_p = loop.sessions, len(world.particles)
    ar = np.arange(n)
    alpha, tau = loop.floats("alpha"), loop.floats("tau")
    q0 = loop.floats("q_init")
    threshold = loop.floats("recall_threshold")
    always = ~loop.flag("memorize_only")
    qp = np.repeat(q0, n_p * 2).reshape(n, n_p, 2)
    qs = qp.copy()
    qm = np.repeat(q0, len(world.objects) * len(world.words)).reshape(
        n, len(world.objects), len(world.words))
    counts = np.zeros((loop.judge.size, n), dtype=np.int64)
    tightened = np.full((n, loop.judge.size), -1, dtype=np.int64)
    out: Arrays = {}
    trace = {k: np.zeros((n, loop.turns), dtype=np.int8)
             for k in ("process", "speech", "motion", "reward")} if loop.trace else {}
    crit = Criterion(n, 2 * n_p) if loop.criteria else None
    right_p, right_s = _correct(loop) if crit is not None else (None, None)
    keep = set(loop.checkpoints)
    sched = loop.schedule
    for i in range(loop.turns):
        turn = i + 1
        part = loop.per_session(sched.particle[:, i])
        obj = loop.per_session(sched.object[:, i])
        word = loop.per_session(sched.word[:, i])
        no = loop.per_session(sched.no[:, i])
        proc = sample_rows(softmax_rows(qp[ar, part], tau),
                           loop.per_session(loop.draws[0, :, i]))
        sp = sample_rows(softmax_rows(qs[ar, part], tau), loop.per_session(loop.draws[1, :, i]))
        recall_p = softmax_rows(qm[ar, obj], tau)[word, ar]
        motion = np.where((proc == _RECALL) & ~(recall_p > threshold), SHAKE, NOD)
        r, hits = loop.reward(counts, i, no, part, motion, sp)
        if hits.any():
            first = hits.T & (tightened < 0)
            tightened[first] = turn
        learn(qp, ar, part, proc, r, alpha)
        learn(qs, ar, part, sp, r, alpha)
        learn(qm, ar, obj, word, np.where(motion == SHAKE, -r, r), alpha,
              where=always | (proc == _MEMORIZE))
        if loop.trace:
            for k, v in (("process", proc), ("speech", sp), ("motion", motion), ("reward", r)):
                trace[k][:, i] = v
        if crit is not None:
            pp, ps = softmax_table(qp, tau), softmax_table(qs, tau)
            holds = np.concatenate([pp[:, np.arange(n_p), right_p],
                                    ps[:, np.arange(n_p), right_s]], axis=1) > loop.threshold
            crit.update(turn, holds)
        if turn in keep:
            out |= {f"q_process@{turn}": qp.copy(), f"q_speech@{turn}": qs.copy(),
                    f"q_memory@{turn}": qm.copy()}
    out |= {"q_process": qp, "q_speech": qs, "q_memory": qm, "tightened": tightened}
    out |= {f"trace_{k}": v for k, v in trace.items()}
    if crit is not None:
        out["criterion"] = crit.since.reshape(n, 2, n_p)
    return out
