"""Batch kernel of the ``stepwise`` learner (:mod:`dalog.learners.stepwise`)."""

from __future__ import annotations

from typing import Final

import numpy as np
import numpy.typing as npt

from dalog.events import Correction, Decision, Utterance
from dalog.learners.base import forced_action
from dalog.learners.batch.criterion import Criterion
from dalog.learners.batch.kernel import Kernel
from dalog.learners.batch.numeric import argmax, diverges, sample, softmax
from dalog.learners.batch.params import ParamSets
from dalog.learners.batch.program import Program
from dalog.learners.batch.result import BatchHistory, BatchResult, pack_bits, to_p_first
from dalog.learners.batch.tables import SplitTable
from dalog.learners.stepwise import CONSISTENCY, MOTION, pair_keys, recorded_belief, state_keys
from dalog.learners.switching import SPEECH
from dalog.protocol import protocol_error

F64 = npt.NDArray[np.float64]

DRAW_BLOCKS: Final = ("memory", "motion", "speech")
DIVERGENCE_BLOCKS: Final = ("memory", "motion", "speech")
SPLIT_BLOCKS: Final = ("motion", "speech")
CRITERION_BLOCKS: Final = ("motion", "speech")
_SHAKE: Final = 1


def read_choices(forced: Decision, event: Utterance | Correction) -> tuple[int, int, int]:
    """(belief, motion, speech) of a recorded decision."""
    hidden = recorded_belief(forced, event)
    if hidden is None:
        raise protocol_error(
            event, "the recorded decision shows no consistency belief; the batch "
            "reducer needs the recording's own hidden choices")
    return (hidden, forced_action(event, "motion", MOTION, forced.motion),
            forced_action(event, "speech", SPEECH, forced.speech))


def run(prog: Program, ps: ParamSets, dr: F64, threshold: float,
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
    mem_p[:] = softmax(np.broadcast_to(q0, (2, size)).copy(), tau)
    motion = SplitTable(n, len(MOTION), q0, tau)
    speech = SplitTable(n, len(SPEECH), q0, tau)
    tables = (motion, speech)
    n_dec, n_rew = prog.decisions, prog.rewards
    div = np.zeros((n_dec, 3, size), dtype=np.bool_)
    split_turn = np.full((2, n, size), -1, dtype=np.int64)
    split_prob = np.full((2, n, size), np.nan)
    rd = np.zeros(size, dtype=np.bool_)
    any_rd = False
    policy = np.full(size, -1, dtype=np.int64)
    crit = [Criterion("stepwise", b, particles, keys, acts, size, threshold, True)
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
                div[d, 0] = np.where(greedy, argmax(mp), sample(mp, dr[d, 0])) != belief
            else:
                div[d, 0] = diverges(mp, dr[d, 0], belief)
            if history:
                h_dp["memory"][d] = mp
                h_ds["memory"][d] = pair
            for b, tab in enumerate(tables):
                pi, c = tab.rows(i, belief)
                mode = tab.mode(i)
                bp = tab.get(tab.p, pi, c, mode)
                a = chosen[b]
                div[d, 1 + b] = diverges(bp, dr[d, 1 + b], a)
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
            p = softmax(q, tau)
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
        mem_p[pair] = softmax(row, tau)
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
            decision_probabilities={k: to_p_first(v) for k, v in h_dp.items()},
            decision_state={k: to_p_first(v) for k, v in h_ds.items()},
            q_after={k: to_p_first(v) for k, v in h_q.items()},
            p_after={k: to_p_first(v) for k, v in h_p.items()},
            visible_after={k: to_p_first(v) for k, v in h_v.items()})
    return BatchResult(
        learner="stepwise", size=size, particles=particles,
        states={"memory": pairs, "motion": keys, "speech": keys},
        actions={"memory": CONSISTENCY, "motion": MOTION, "speech": SPEECH},
        q={"memory": to_p_first(mem_q), "motion": to_p_first(motion.q),
           "speech": to_p_first(speech.q)},
        p={"memory": to_p_first(mem_p), "motion": to_p_first(motion.p),
           "speech": to_p_first(speech.p)},
        visible={"memory": np.ones((size, len(pairs)), dtype=np.bool_),
                 "motion": to_p_first(motion.visible()),
                 "speech": to_p_first(speech.visible())},
        decision_turn=prog.turn, decision_attempt=prog.attempt,
        divergence_blocks=DIVERGENCE_BLOCKS, divergence_bits=pack_bits(div),
        recall_probability=np.zeros((size, 0)), verified=np.zeros((size, 0), dtype=np.bool_),
        split_blocks=SPLIT_BLOCKS, split_turn=to_p_first(split_turn),
        split_probability=to_p_first(split_prob), policy_turn=policy,
        reward_turn=prog.reward_turn, criterion_blocks=CRITERION_BLOCKS,
        criterion_turn=to_p_first(np.stack([c.result() for c in crit])),
        criterion_defined=np.stack([c.defined for c in crit]), threshold=threshold,
        history=hist)



KERNEL: Final = Kernel("stepwise", DRAW_BLOCKS, DIVERGENCE_BLOCKS, SPLIT_BLOCKS,
                       CRITERION_BLOCKS, read_choices, run)
