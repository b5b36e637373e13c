"""Batch kernel of the ``switching`` learner (:mod:`dalog.learners.switching`)."""

from __future__ import annotations

from typing import Final

import numpy as np
import numpy.typing as npt

from dalog.events import Correction, Decision, Utterance
from dalog.learners.base import forced_action
from dalog.learners.batch.criterion import Criterion
from dalog.learners.batch.kernel import Kernel
from dalog.learners.batch.numeric import diverges, softmax
from dalog.learners.batch.params import ParamSets
from dalog.learners.batch.program import Program
from dalog.learners.batch.result import BatchHistory, BatchResult, pack_bits, to_p_first
from dalog.learners.switching import PROCESS, SPEECH
from dalog.protocol import protocol_error

F64 = npt.NDArray[np.float64]

DRAW_BLOCKS: Final = ("process", "speech")
DIVERGENCE_BLOCKS: Final = ("process", "speech", "motion")
CRITERION_BLOCKS: Final = ("process", "speech")
_NOD: Final = 0
_SHAKE: Final = 1
_OTHER: Final = 2
_RECALL: Final = 1
_MEMORIZE: Final = 0


def read_choices(forced: Decision, event: Utterance | Correction) -> tuple[int, int, int]:
    """(process, motion: 0 nod / 1 shake / 2 any other name, speech) of a recorded
    decision."""
    bc = forced.blocks.get("process")
    if bc is None:
        raise protocol_error(
            event, "the recorded decision shows no process; the batch reducer "
            "needs the recording's own hidden choices")
    return (forced_action(event, "process", PROCESS, bc.action),
            {"nod": _NOD, "shake": _SHAKE}.get(forced.motion, _OTHER),
            forced_action(event, "speech", SPEECH, forced.speech))


def run(prog: Program, ps: ParamSets, dr: F64, threshold: float,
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
        p[:] = softmax(np.broadcast_to(q0, (actions, size)).copy(), tau)
        return q, p

    proc_q, proc_p = filled(n, 2)
    sp_q, sp_p = filled(n, 2)
    mem_q, mem_p = filled(len(objects), len(words))
    n_dec, n_rew = prog.decisions, prog.rewards
    div = np.zeros((n_dec, 3, size), dtype=np.bool_)
    rp_all = np.full((n_dec, size), np.nan)
    ver_all = np.zeros((n_dec, size), dtype=np.bool_)
    crit = [Criterion("switching", "process", particles, particles, PROCESS, size,
                       threshold, False),
            Criterion("switching", "speech", particles, particles, SPEECH, size,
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
            div[d, 0] = diverges(pp, dr[d, 0], proc)
            div[d, 1] = diverges(spp, dr[d, 1], sp)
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
            p_t[i] = softmax(row, tau)
        if all_always or proc == _MEMORIZE:
            row = mem_q[o]
            rm = -r if mc == _SHAKE else r
            row[w] = row[w] + alpha * (rm - row[w])
            mem_p[o] = softmax(row, tau)
        else:
            rm = -r if mc == _SHAKE else r
            new = mem_q[o].copy()
            new[w] = new[w] + alpha * (rm - new[w])
            np.copyto(mem_q[o], new, where=always)
            np.copyto(mem_p[o], softmax(new, tau), where=always)
        crit[0].update(i, t, proc_p, None, 0)
        crit[1].update(i, t, sp_p, None, 0)
        if history:
            h_q["process"][k], h_p["process"][k] = proc_q, proc_p
            h_q["speech"][k], h_p["speech"][k] = sp_q, sp_p
            h_q["memory"][k], h_p["memory"][k] = mem_q, mem_p
    hist = None
    if history:
        hist = BatchHistory(
            decision_probabilities={k: to_p_first(v) for k, v in h_dp.items()},
            decision_state={k: to_p_first(v) for k, v in h_ds.items()},
            q_after={k: to_p_first(v) for k, v in h_q.items()},
            p_after={k: to_p_first(v) for k, v in h_p.items()},
            visible_after={k: np.ones((size, n_rew, v.shape[1]), dtype=np.bool_)
                           for k, v in h_q.items()})
    return BatchResult(
        learner="switching", size=size, particles=particles,
        states={"process": particles, "speech": particles, "memory": objects},
        actions={"process": PROCESS, "speech": SPEECH, "memory": words},
        q={"process": to_p_first(proc_q), "speech": to_p_first(sp_q),
           "memory": to_p_first(mem_q)},
        p={"process": to_p_first(proc_p), "speech": to_p_first(sp_p),
           "memory": to_p_first(mem_p)},
        visible={"process": np.ones((size, n), dtype=np.bool_),
                 "speech": np.ones((size, n), dtype=np.bool_),
                 "memory": np.ones((size, len(objects)), dtype=np.bool_)},
        decision_turn=prog.turn, decision_attempt=prog.attempt,
        divergence_blocks=DIVERGENCE_BLOCKS, divergence_bits=pack_bits(div),
        recall_probability=to_p_first(rp_all), verified=to_p_first(ver_all),
        split_blocks=(), split_turn=np.full((size, 0, n), -1, dtype=np.int64),
        split_probability=np.full((size, 0, n), np.nan),
        policy_turn=np.full(size, -1, dtype=np.int64), reward_turn=prog.reward_turn,
        criterion_blocks=CRITERION_BLOCKS,
        criterion_turn=to_p_first(np.stack([c.result() for c in crit])),
        criterion_defined=np.stack([c.defined for c in crit]), threshold=threshold,
        history=hist)



KERNEL: Final = Kernel("switching", DRAW_BLOCKS, DIVERGENCE_BLOCKS, (), CRITERION_BLOCKS,
                       read_choices, run)
