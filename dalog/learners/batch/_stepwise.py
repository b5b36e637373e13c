"""Batch kernel of the ``stepwise`` learner (:mod:`dalog.learners.stepwise`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

import numpy as np
import numpy.typing as npt

from dalog.events import Correction, Decision, Utterance
from dalog.learners.base import forced_action
from dalog.learners.batch._criterion import criterion_table
from dalog.learners.batch._kernel import Kernel
from dalog.learners.batch._program import Program, padded, segments
from dalog.learners.batch._result import BatchHistory, BatchResult, to_p_first
from dalog.learners.batch.lanes import (
    LANES,
    from_lanes,
    lane_count,
    per_set,
    to_lanes,
)
from dalog.learners.batch.params import ParamSets
from dalog.learners.stepwise import CONSISTENCY, MOTION, pair_keys, recorded_belief, state_keys
from dalog.learners.switching import SPEECH
from dalog.world.protocol import protocol_error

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


def run(prog: Program, ps: ParamSets, seeds: Sequence[int], threshold: float,
        history: bool, decisions: bool) -> BatchResult:
    """Every parameter set of ``ps`` through ``prog`` (one block), in lanes (:mod:`.lanes`)."""
    from dalog.learners.batch import _stepwise_loops as loops

    world = prog.world
    particles = world.particles
    n, nw = len(particles), len(world.words)
    keys, pairs = state_keys(world), pair_keys(world)
    size = ps.size
    c, lanes = lane_count(size), LANES
    width = c * lanes
    n_mo, n_sp, n_mem = len(MOTION), len(SPEECH), len(CONSISTENCY)
    lane = np.zeros((c, loops.NL, lanes))
    for f, k in ((loops.L_ALPHA, "alpha"), (loops.L_TAU, "tau"), (loops.L_THR, "split_threshold")):
        lane[:, f] = to_lanes(ps.floats(k))
    for f, k, v in ((loops.L_ZERO, "split_init", "zero"), (loops.L_GREEDY, "consistency",
                     "greedy"), (loops.L_BOTH, "memory_update", "both")):
        lane[:, f] = to_lanes(ps.option_is(k, v).astype(np.float64))
    lint = np.zeros((c, loops.NI, lanes), dtype=np.int64)
    lint[:, loops.I_POLICY] = lint[:, loops.I_FIRST] = -1
    q0 = to_lanes(ps.floats("q_init"))[:, None, None, :]
    part = np.zeros((c, n, loops.NP, lanes))
    part[:, :, loops.P_MQ:loops.P_MQ + 2 * n_mo] = q0
    part[:, :, loops.P_MP:loops.P_MP + 2 * n_mo] = 1.0 / n_mo  # softmax of equal values
    part[:, :, loops.P_SQ:loops.P_SQ + 2 * n_sp] = q0
    part[:, :, loops.P_SP:loops.P_SP + 2 * n_sp] = 1.0 / n_sp
    part[:, :, loops.P_PROB:loops.P_PROB + 2] = np.nan
    pint = np.full((c, n, loops.NT, lanes), -1, dtype=np.int64)
    mem = np.zeros((c, len(pairs), loops.NM, lanes))
    mem[:, :, loops.M_Q:loops.M_Q + n_mem] = q0
    mem[:, :, loops.M_P:loops.M_P + n_mem] = 1.0 / n_mem
    n_dec, n_rew = prog.decisions, prog.rewards
    bits = np.zeros((n_dec if decisions else 0, width), dtype=np.uint8)
    crit = np.stack([criterion_table("stepwise", blk, particles, keys, acts, True)
                     for blk, acts in (("motion", MOTION), ("speech", SPEECH))])
    dh = n_dec if history else 0
    hdp = np.empty((dh, 7, c, lanes))
    hds = np.empty((dh, 3, c, lanes), dtype=np.int64)
    out_mo = np.empty((c, 2, 3 * n, n_mo, lanes))
    out_sp = np.empty((c, 2, 3 * n, n_sp, lanes))
    vis = np.empty((c, 2, 3 * n, lanes), dtype=np.uint8)
    h = n_rew if history else 0
    h_mem = np.empty((h, 2, len(pairs), n_mem, width))
    h_mo = np.empty((h, 2, 3 * n, n_mo, width))
    h_sp = np.empty((h, 2, 3 * n, n_sp, width))
    h_vis = np.empty((h, 2, 3 * n, width), dtype=np.uint8)
    dec = prog.decision_table()
    for groups, dbase, dr in segments(prog, padded(seeds, width), DRAW_BLOCKS):
        loops.program(groups, prog.reward_value, prog.reward_turn, dec, dr, dbase, nw, n,
                      lane.reshape(-1), lint.reshape(-1), part.reshape(-1), pint.reshape(-1),
                      mem.reshape(-1), bits, crit, threshold, hdp, hds, h_mem, h_mo, h_sp,
                      h_vis, out_mo, out_sp, vis)
    cond = part[:, :, loops.P_COND:loops.P_COND + 2].transpose(0, 2, 1, 3)
    since = pint[:, :, loops.T_SINCE:loops.T_SINCE + 2].transpose(0, 2, 1, 3)
    split_turn = pint[:, :, loops.T_SPLIT:loops.T_SPLIT + 2].transpose(0, 2, 1, 3)
    split_prob = part[:, :, loops.P_PROB:loops.P_PROB + 2].transpose(0, 2, 1, 3)
    hist = None
    if history:
        h_dec = per_set(hdp, size)
        h_ds = per_set(hds, size)
        hist = BatchHistory(
            decision_probabilities={"memory": h_dec[:, :, 0:2], "motion": h_dec[:, :, 2:5],
                                    "speech": h_dec[:, :, 5:7]},
            decision_state={b: np.ascontiguousarray(h_ds[:, :, k])
                            for k, b in enumerate(("memory", "motion", "speech"))},
            q_after={b: to_p_first(v[:, 0, ..., :size]) for b, v in
                     (("memory", h_mem), ("motion", h_mo), ("speech", h_sp))},
            p_after={b: to_p_first(v[:, 1, ..., :size]) for b, v in
                     (("memory", h_mem), ("motion", h_mo), ("speech", h_sp))},
            visible_after={"memory": np.ones((size, n_rew, len(pairs)), dtype=np.bool_),
                           "motion": to_p_first(h_vis[:, 0, :, :size]).astype(np.bool_),
                           "speech": to_p_first(h_vis[:, 1, :, :size]).astype(np.bool_)})
    counts = from_lanes(lint, size)
    mem_q = mem[:, :, loops.M_Q:loops.M_Q + n_mem]
    mem_p = mem[:, :, loops.M_P:loops.M_P + n_mem]
    return BatchResult(
        learner="stepwise", size=size, particles=particles,
        states={"memory": pairs, "motion": keys, "speech": keys},
        actions={"memory": CONSISTENCY, "motion": MOTION, "speech": SPEECH},
        q={"memory": from_lanes(mem_q, size), "motion": from_lanes(out_mo[:, 0], size),
           "speech": from_lanes(out_sp[:, 0], size)},
        p={"memory": from_lanes(mem_p, size), "motion": from_lanes(out_mo[:, 1], size),
           "speech": from_lanes(out_sp[:, 1], size)},
        visible={"memory": np.ones((size, len(pairs)), dtype=np.bool_),
                 "motion": from_lanes(vis[:, 0], size).astype(np.bool_),
                 "speech": from_lanes(vis[:, 1], size).astype(np.bool_)},
        decision_turn=prog.turn, decision_attempt=prog.attempt,
        divergence_blocks=DIVERGENCE_BLOCKS, divergence_total=counts[:, loops.I_NDIV],
        divergence_first=counts[:, loops.I_FIRST],
        divergence_bits=np.ascontiguousarray(bits[:, :size].T),
        recall_probability=np.zeros((size, 0)), verified=np.zeros((size, 0), dtype=np.bool_),
        split_blocks=SPLIT_BLOCKS, split_turn=from_lanes(split_turn, size),
        split_probability=from_lanes(split_prob, size), policy_turn=counts[:, loops.I_POLICY],
        reward_turn=prog.reward_turn, criterion_blocks=CRITERION_BLOCKS,
        criterion_turn=from_lanes(np.where(cond != 0.0, since, -1), size),
        criterion_defined=crit[:, :, 0] != 0, threshold=threshold, history=hist)


KERNEL: Final = Kernel("stepwise", DRAW_BLOCKS, DIVERGENCE_BLOCKS, SPLIT_BLOCKS,
                       CRITERION_BLOCKS, read_choices, run)
