"""Batch kernel of the ``switching`` learner (:mod:`dalog.learners.switching`)."""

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
from dalog.learners.switching import PROCESS, SPEECH
from dalog.world.protocol import protocol_error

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


def run(prog: Program, ps: ParamSets, seeds: Sequence[int], threshold: float,
        history: bool, decisions: bool) -> BatchResult:
    """Every parameter set of ``ps`` through ``prog`` (one block), in lanes (:mod:`.lanes`)."""
    from dalog.learners.batch import _switching_loops as loops

    world = prog.world
    particles, objects, words = world.particles, world.objects, world.words
    n, nw = len(particles), len(words)
    size = ps.size
    c, lanes = lane_count(size), LANES
    width = c * lanes
    n_pr, n_sp = len(PROCESS), len(SPEECH)
    lane = np.zeros((c, loops.NL, lanes))
    for f, k in ((loops.L_ALPHA, "alpha"), (loops.L_TAU, "tau"),
                 (loops.L_RTHR, "recall_threshold")):
        lane[:, f] = to_lanes(ps.floats(k))
    always = ps.option_is("memory_update", "always")
    lane[:, loops.L_ALWAYS] = to_lanes(always.astype(np.float64))
    lint = np.zeros((c, loops.NI, lanes), dtype=np.int64)
    lint[:, loops.I_FIRST] = -1
    q0 = to_lanes(ps.floats("q_init"))[:, None, None, :]
    part = np.zeros((c, n, loops.NP, lanes))
    part[:, :, loops.P_PQ:loops.P_PQ + n_pr] = q0
    part[:, :, loops.P_PP:loops.P_PP + n_pr] = 1.0 / n_pr  # softmax of equal values
    part[:, :, loops.P_SQ:loops.P_SQ + n_sp] = q0
    part[:, :, loops.P_SP:loops.P_SP + n_sp] = 1.0 / n_sp
    pint = np.full((c, n, loops.NT, lanes), -1, dtype=np.int64)
    mem = np.empty((c, len(objects), 2 * nw, lanes))
    mem[:, :, :nw] = q0
    mem[:, :, nw:] = 1.0 / nw
    ex = np.zeros(nw * lanes)
    n_dec, n_rew = prog.decisions, prog.rewards
    keep = n_dec if decisions else 0
    bits = np.zeros((keep, width), dtype=np.uint8)
    rp_all = np.full((keep, width), np.nan)
    ver_all = np.zeros((keep, width), dtype=np.uint8)
    crit = np.stack([criterion_table("switching", blk, particles, particles, acts, False)
                     for blk, acts in (("process", PROCESS), ("speech", SPEECH))])
    hdp = np.empty((n_dec if history else 0, 4, c, lanes))
    h = n_rew if history else 0
    h_pr = np.empty((h, 2, n, n_pr, width))
    h_sp = np.empty((h, 2, n, n_sp, width))
    h_mem = np.empty((h, 2, len(objects), nw, width))
    dec = prog.decision_table()
    for groups, dbase, dr in segments(prog, padded(seeds, width), DRAW_BLOCKS):
        loops.program(groups, prog.reward_value, prog.reward_turn, dec, dr, dbase, n,
                      len(objects), nw, bool(always.any()), lane.reshape(-1),
                      lint.reshape(-1), part.reshape(-1), pint.reshape(-1), mem.reshape(-1), ex,
                      crit, threshold, bits, rp_all, ver_all, hdp, h_pr, h_sp, h_mem)
    cond = part[:, :, loops.P_COND:loops.P_COND + 2].transpose(0, 2, 1, 3)
    since = pint[:, :, loops.T_SINCE:loops.T_SINCE + 2].transpose(0, 2, 1, 3)
    hist = None
    if history:
        h_dec = per_set(hdp, size)
        states = np.broadcast_to(np.asarray(prog.particle, dtype=np.int64), (size, n_dec))
        hists = (("process", h_pr), ("speech", h_sp), ("memory", h_mem))
        hist = BatchHistory(
            decision_probabilities={"process": h_dec[:, :, 0:2], "speech": h_dec[:, :, 2:4]},
            decision_state={"process": states.copy(), "speech": states.copy()},
            q_after={b: to_p_first(v[:, 0, ..., :size]) for b, v in hists},
            p_after={b: to_p_first(v[:, 1, ..., :size]) for b, v in hists},
            visible_after={b: np.ones((size, n_rew, v.shape[2]), dtype=np.bool_)
                           for b, v in hists})
    counts = from_lanes(lint, size)
    tabs = (("process", part[:, :, loops.P_PQ:loops.P_PQ + 2 * n_pr].reshape(c, n, 2, n_pr, lanes)),
            ("speech", part[:, :, loops.P_SQ:loops.P_SQ + 2 * n_sp].reshape(c, n, 2, n_sp, lanes)),
            ("memory", mem.reshape(c, len(objects), 2, nw, lanes)))
    return BatchResult(
        learner="switching", size=size, particles=particles,
        states={"process": particles, "speech": particles, "memory": objects},
        actions={"process": PROCESS, "speech": SPEECH, "memory": words},
        q={b: from_lanes(v[:, :, 0], size) for b, v in tabs},
        p={b: from_lanes(v[:, :, 1], size) for b, v in tabs},
        visible={"process": np.ones((size, n), dtype=np.bool_),
                 "speech": np.ones((size, n), dtype=np.bool_),
                 "memory": np.ones((size, len(objects)), dtype=np.bool_)},
        decision_turn=prog.turn, decision_attempt=prog.attempt,
        divergence_blocks=DIVERGENCE_BLOCKS, divergence_total=counts[:, loops.I_NDIV],
        divergence_first=counts[:, loops.I_FIRST],
        divergence_bits=np.ascontiguousarray(bits[:, :size].T),
        recall_probability=to_p_first(rp_all[:, :size]),
        verified=to_p_first(ver_all[:, :size]).astype(np.bool_),
        split_blocks=(), split_turn=np.full((size, 0, n), -1, dtype=np.int64),
        split_probability=np.full((size, 0, n), np.nan),
        policy_turn=np.full(size, -1, dtype=np.int64), reward_turn=prog.reward_turn,
        criterion_blocks=CRITERION_BLOCKS,
        criterion_turn=from_lanes(np.where(cond != 0.0, since, -1), size),
        criterion_defined=crit[:, :, 0] != 0, threshold=threshold, history=hist)


KERNEL: Final = Kernel("switching", DRAW_BLOCKS, DIVERGENCE_BLOCKS, (), CRITERION_BLOCKS,
                       read_choices, run)
