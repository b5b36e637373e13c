"""Batch kernel of the ``switching`` learner (:mod:`dalog.learners.switching`)."""

from __future__ import annotations

from typing import Final

import numpy as np
import numpy.typing as npt

from dalog.events import Correction, Decision, Utterance
from dalog.learners.base import forced_action
from dalog.learners.batch.criterion import criterion_table
from dalog.learners.batch.kernel import Kernel
from dalog.learners.batch.numeric import filled
from dalog.learners.batch.params import ParamSets
from dalog.learners.batch.program import Program
from dalog.learners.batch.result import BatchHistory, BatchResult, to_p_first
from dalog.learners.switching import PROCESS, SPEECH
from dalog.protocol import protocol_error

F64 = npt.NDArray[np.float64]

DRAW_BLOCKS: Final = ("process", "speech")
DIVERGENCE_BLOCKS: Final = ("process", "speech", "motion")
CRITERION_BLOCKS: Final = ("process", "speech")
_NOD: Final = 0
_SHAKE: Final = 1
_OTHER: Final = 2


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


def run(prog: Program, ps: ParamSets, dr: F64, threshold: float, history: bool,
        decisions: bool) -> BatchResult:
    """Every parameter set of ``ps`` through ``prog`` (one block: the arrays hold them all)."""
    from dalog.learners.batch import switching_loops as loops

    world = prog.world
    particles, objects, words = world.particles, world.objects, world.words
    n = len(particles)
    size = ps.size
    alpha, tau, q0 = ps.floats("alpha"), ps.floats("tau"), ps.floats("q_init")
    rthr = ps.floats("recall_threshold")
    always = ps.option_is("memory_update", "always").astype(np.uint8)
    pr_q, pr_p = filled((n,), len(PROCESS), q0, tau)
    sp_q, sp_p = filled((n,), len(SPEECH), q0, tau)
    mem_q, mem_p = filled((len(objects),), len(words), q0, tau)
    n_dec, n_rew = prog.decisions, prog.rewards
    keep = n_dec if decisions else 0
    bits = np.zeros((keep, size), dtype=np.uint8)
    rp_all = np.full((keep, size), np.nan)
    ver_all = np.zeros((keep, size), dtype=np.uint8)
    ndiv = np.zeros(size, dtype=np.int64)
    first = np.full(size, -1, dtype=np.int64)
    crit = np.stack([criterion_table("switching", blk, particles, particles, acts, False)
                     for blk, acts in (("process", PROCESS), ("speech", SPEECH))])
    cond = np.zeros((2, n, size), dtype=np.uint8)
    since = np.full((2, n, size), -1, dtype=np.int64)
    x = np.zeros((4 + len(words), size))
    hdp = np.empty((n_dec if history else 0, 4, size))
    h = n_rew if history else 0
    h_pr, h_sp = np.empty((h, 2, *pr_q.shape)), np.empty((h, 2, *sp_q.shape))
    h_mem = np.empty((h, 2, *mem_q.shape))
    loops.program(prog.turn_group_table(), prog.reward_value, prog.reward_turn,
                  prog.decision_table(), dr, alpha, tau, rthr, always, pr_q, pr_p, sp_q, sp_p,
                  mem_q, mem_p, ndiv, first, bits, rp_all, ver_all, hdp, crit, cond, since,
                  threshold, x, h_pr, h_sp, h_mem)
    hist = None
    if history:
        h_dec = to_p_first(hdp)
        states = np.broadcast_to(np.asarray(prog.particle, dtype=np.int64), (size, n_dec))
        hist = BatchHistory(
            decision_probabilities={"process": h_dec[:, :, 0:2], "speech": h_dec[:, :, 2:4]},
            decision_state={"process": states.copy(), "speech": states.copy()},
            q_after={b: to_p_first(v[:, 0]) for b, v in
                     (("process", h_pr), ("speech", h_sp), ("memory", h_mem))},
            p_after={b: to_p_first(v[:, 1]) for b, v in
                     (("process", h_pr), ("speech", h_sp), ("memory", h_mem))},
            visible_after={b: np.ones((size, n_rew, v.shape[2]), dtype=np.bool_)
                           for b, v in (("process", h_pr), ("speech", h_sp),
                                        ("memory", h_mem))})
    return BatchResult(
        learner="switching", size=size, particles=particles,
        states={"process": particles, "speech": particles, "memory": objects},
        actions={"process": PROCESS, "speech": SPEECH, "memory": words},
        q={"process": to_p_first(pr_q), "speech": to_p_first(sp_q),
           "memory": to_p_first(mem_q)},
        p={"process": to_p_first(pr_p), "speech": to_p_first(sp_p),
           "memory": to_p_first(mem_p)},
        visible={"process": np.ones((size, n), dtype=np.bool_),
                 "speech": np.ones((size, n), dtype=np.bool_),
                 "memory": np.ones((size, len(objects)), dtype=np.bool_)},
        decision_turn=prog.turn, decision_attempt=prog.attempt,
        divergence_blocks=DIVERGENCE_BLOCKS, divergence_total=ndiv, divergence_first=first,
        divergence_bits=np.ascontiguousarray(bits.T),
        recall_probability=to_p_first(rp_all), verified=to_p_first(ver_all).astype(np.bool_),
        split_blocks=(), split_turn=np.full((size, 0, n), -1, dtype=np.int64),
        split_probability=np.full((size, 0, n), np.nan),
        policy_turn=np.full(size, -1, dtype=np.int64), reward_turn=prog.reward_turn,
        criterion_blocks=CRITERION_BLOCKS,
        criterion_turn=to_p_first(np.where(cond != 0, since, -1)),
        criterion_defined=crit[:, :, 0] != 0, threshold=threshold, history=hist)


KERNEL: Final = Kernel("switching", DRAW_BLOCKS, DIVERGENCE_BLOCKS, (), CRITERION_BLOCKS,
                       read_choices, run)
