"""Batch kernel of the ``stepwise`` learner (:mod:`dalog.learners.stepwise`)."""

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
from dalog.learners.stepwise import CONSISTENCY, MOTION, pair_keys, recorded_belief, state_keys
from dalog.learners.switching import SPEECH
from dalog.protocol import protocol_error

F64 = npt.NDArray[np.float64]

DRAW_BLOCKS: Final = ("memory", "motion", "speech")
DIVERGENCE_BLOCKS: Final = ("memory", "motion", "speech")
SPLIT_BLOCKS: Final = ("motion", "speech")
CRITERION_BLOCKS: Final = ("motion", "speech")


def read_choices(forced: Decision, event: Utterance | Correction) -> tuple[int, int, int]:
    """(belief, motion, speech) of a recorded decision."""
    hidden = recorded_belief(forced, event)
    if hidden is None:
        raise protocol_error(
            event, "the recorded decision shows no consistency belief; the batch "
            "reducer needs the recording's own hidden choices")
    return (hidden, forced_action(event, "motion", MOTION, forced.motion),
            forced_action(event, "speech", SPEECH, forced.speech))


def run(prog: Program, ps: ParamSets, dr: F64, threshold: float, history: bool,
        decisions: bool) -> BatchResult:
    """Every parameter set of ``ps`` through ``prog`` (one block: the arrays hold them all)."""
    from dalog.learners.batch import stepwise_loops as loops

    world = prog.world
    particles = world.particles
    n, nw = len(particles), len(world.words)
    keys, pairs = state_keys(world), pair_keys(world)
    size = ps.size
    alpha, tau, q0 = ps.floats("alpha"), ps.floats("tau"), ps.floats("q_init")
    thr = ps.floats("split_threshold")
    flags = np.stack([ps.option_is("split_init", "zero"), ps.option_is("consistency", "greedy"),
                      ps.option_is("memory_update", "both")]).astype(np.uint8)
    mo_q, mo_p = filled((n, 2), len(MOTION), q0, tau)
    sp_q, sp_p = filled((n, 2), len(SPEECH), q0, tau)
    mem_q, mem_p = filled((len(pairs),), len(CONSISTENCY), q0, tau)
    fmo_q, fmo_p = np.empty((n, len(MOTION), size)), np.empty((n, len(MOTION), size))
    fsp_q, fsp_p = np.empty((n, len(SPEECH), size)), np.empty((n, len(SPEECH), size))
    split = np.zeros((2, n, size), dtype=np.uint8)
    split_turn = np.full((2, n, size), -1, dtype=np.int64)
    split_prob = np.full((2, n, size), np.nan)
    rd = np.zeros(size, dtype=np.uint8)
    policy = np.full(size, -1, dtype=np.int64)
    ndiv = np.zeros(size, dtype=np.int64)
    first = np.full(size, -1, dtype=np.int64)
    n_dec, n_rew = prog.decisions, prog.rewards
    bits = np.zeros((n_dec if decisions else 0, size), dtype=np.uint8)
    crit = np.stack([criterion_table("stepwise", blk, particles, keys, acts, True)
                     for blk, acts in (("motion", MOTION), ("speech", SPEECH))])
    cond = np.zeros((2, n, size), dtype=np.uint8)
    since = np.full((2, n, size), -1, dtype=np.int64)
    det = np.zeros((2, size), dtype=np.uint8)
    dprob = np.zeros((2, size))
    x = np.empty((7, size))
    hdp = np.empty((n_dec if history else 0, 7, size))
    hds = np.empty((n_dec if history else 0, 3, size), dtype=np.int64)
    out_mo = np.empty((2, 3 * n, len(MOTION), size))
    out_sp = np.empty((2, 3 * n, len(SPEECH), size))
    vis = np.empty((2, 3 * n, size), dtype=np.uint8)
    rows, acts = (len(keys), len(pairs)), (len(MOTION), len(SPEECH), len(CONSISTENCY))
    h = n_rew if history else 0
    h_mem = np.empty((h, 2, rows[1], acts[2], size))
    h_mo = np.empty((h, 2, rows[0], acts[0], size))
    h_sp = np.empty((h, 2, rows[0], acts[1], size))
    h_vis = np.empty((h, 2, rows[0], size), dtype=np.uint8)
    loops.program(prog.turn_group_table(), prog.reward_value, prog.reward_turn,
                  prog.decision_table(), dr, alpha, tau, thr, flags, nw, mo_q, mo_p, sp_q,
                  sp_p, mem_q, mem_p, fmo_q, fmo_p, fsp_q, fsp_p, split, split_turn,
                  split_prob, rd, policy, ndiv, first, bits, hdp, hds, crit, cond, since,
                  threshold, det, dprob, x, out_mo, out_sp, vis, h_mem, h_mo, h_sp, h_vis)
    hist = None
    if history:
        h_dec = to_p_first(hdp)
        h_ds = to_p_first(hds)
        hist = BatchHistory(
            decision_probabilities={"memory": h_dec[:, :, 0:2], "motion": h_dec[:, :, 2:5],
                                    "speech": h_dec[:, :, 5:7]},
            decision_state={b: np.ascontiguousarray(h_ds[:, :, c])
                            for c, b in enumerate(("memory", "motion", "speech"))},
            q_after={b: to_p_first(v[:, 0]) for b, v in
                     (("memory", h_mem), ("motion", h_mo), ("speech", h_sp))},
            p_after={b: to_p_first(v[:, 1]) for b, v in
                     (("memory", h_mem), ("motion", h_mo), ("speech", h_sp))},
            visible_after={"memory": np.ones((size, n_rew, len(pairs)), dtype=np.bool_),
                           "motion": to_p_first(h_vis[:, 0]).astype(np.bool_),
                           "speech": to_p_first(h_vis[:, 1]).astype(np.bool_)})
    return BatchResult(
        learner="stepwise", size=size, particles=particles,
        states={"memory": pairs, "motion": keys, "speech": keys},
        actions={"memory": CONSISTENCY, "motion": MOTION, "speech": SPEECH},
        q={"memory": to_p_first(mem_q), "motion": to_p_first(out_mo[0]),
           "speech": to_p_first(out_sp[0])},
        p={"memory": to_p_first(mem_p), "motion": to_p_first(out_mo[1]),
           "speech": to_p_first(out_sp[1])},
        visible={"memory": np.ones((size, len(pairs)), dtype=np.bool_),
                 "motion": to_p_first(vis[0]).astype(np.bool_),
                 "speech": to_p_first(vis[1]).astype(np.bool_)},
        decision_turn=prog.turn, decision_attempt=prog.attempt,
        divergence_blocks=DIVERGENCE_BLOCKS, divergence_total=ndiv, divergence_first=first,
        divergence_bits=np.ascontiguousarray(bits.T),
        recall_probability=np.zeros((size, 0)), verified=np.zeros((size, 0), dtype=np.bool_),
        split_blocks=SPLIT_BLOCKS, split_turn=to_p_first(split_turn),
        split_probability=to_p_first(split_prob), policy_turn=policy,
        reward_turn=prog.reward_turn, criterion_blocks=CRITERION_BLOCKS,
        criterion_turn=to_p_first(np.where(cond != 0, since, -1)),
        criterion_defined=crit[:, :, 0] != 0, threshold=threshold, history=hist)


KERNEL: Final = Kernel("stepwise", DRAW_BLOCKS, DIVERGENCE_BLOCKS, SPLIT_BLOCKS,
                       CRITERION_BLOCKS, read_choices, run)
