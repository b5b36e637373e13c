"""Compiled loops of the switching batch kernel (see :mod:`.switching`).

Tables ``(row, action, set)``: process and speech rows are the particles, memory rows the
objects with the words as actions. Each loop follows the scalar learner's order of
operations (``q + alpha * (r - q)``; softmax ``exp((q - max) / tau)`` summed left to
right; sampling by sequential cumulative sums).
"""

from __future__ import annotations

import numba
import numpy as np
import numpy.typing as npt

from dalog.learners.batch.jit import compiled, compiled_with_numpy, diverges2

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
U8 = npt.NDArray[np.uint8]

_NOD = 0
_SHAKE = 1
_MEMORIZE = 0
_RECALL = 1


@compiled
def turn(dec: I64, dr: F64, d0: int, d1: int, alpha: F64, tau: F64, rthr: F64,
         always: U8, pr_q: F64, pr_p: F64, sp_q: F64, sp_p: F64, mem_q: F64, mem_p: F64,
         ndiv: I64, first: I64, bits: U8, rp_all: F64, ver_all: U8, hdp: F64, k: int,
         r: float, x: F64) -> None:
    """Decisions ``d0..d1-1`` (divergences, recall checks; per decision where ``bits`` /
    ``rp_all`` / ``hdp`` have rows), then, if ``k >= 0``, the first half of reward
    ``k``: eq. (1) on the last decision's rows and the softmax arguments into ``x``
    (process 0-1, speech 2-3, memory 4...; the memory row only where it learns)."""
    size = alpha.shape[0]
    s_all = dr.shape[2] == 1
    i = o = w = proc = sp = mc = 0
    for d in range(d0, d1):
        o, w, i = dec[d, 2], dec[d, 3], dec[d, 4]
        proc, mc, sp = dec[d, 5], dec[d, 6], dec[d, 7]
        dd = d
        for j in range(size):
            sj = 0 if s_all else j
            div = diverges2(pr_p[i, 0, j], pr_p[i, 1, j], dr[dd, 0, sj], proc, 0)
            div |= diverges2(sp_p[i, 0, j], sp_p[i, 1, j], dr[dd, 1, sj], sp, 0) << 1
            if proc == _RECALL:
                rp = mem_p[o, w, j]
                ver = rp > rthr[j]
                if (_NOD if ver else _SHAKE) != mc:
                    div |= 4
                if rp_all.shape[0]:
                    rp_all[d, j] = rp
                    ver_all[d, j] = ver
            elif mc != _NOD:
                div |= 4
            if div:
                ndiv[j] += 1
                if first[j] < 0:
                    first[j] = dec[d, 0]
            if bits.shape[0]:
                bits[d, j] = div
        if hdp.shape[0]:
            for j in range(size):
                hdp[d, 0, j], hdp[d, 1, j] = pr_p[i, 0, j], pr_p[i, 1, j]
                hdp[d, 2, j], hdp[d, 3, j] = sp_p[i, 0, j], sp_p[i, 1, j]
    if k < 0:
        return
    rm = -r if mc == _SHAKE else r
    nw = mem_q.shape[1]
    for j in range(size):
        a_, t_ = alpha[j], tau[j]
        q = pr_q[i, proc, j]
        pr_q[i, proc, j] = q + a_ * (r - q)
        q0, q1 = pr_q[i, 0, j], pr_q[i, 1, j]
        m = max(q0, q1)
        x[0, j], x[1, j] = (q0 - m) / t_, (q1 - m) / t_
        q = sp_q[i, sp, j]
        sp_q[i, sp, j] = q + a_ * (r - q)
        q0, q1 = sp_q[i, 0, j], sp_q[i, 1, j]
        m = max(q0, q1)
        x[2, j], x[3, j] = (q0 - m) / t_, (q1 - m) / t_
        if proc == _MEMORIZE or always[j]:
            q = mem_q[o, w, j]
            mem_q[o, w, j] = q + a_ * (rm - q)
            m = mem_q[o, 0, j]
            for a in range(1, nw):
                m = max(m, mem_q[o, a, j])
            for a in range(nw):
                x[4 + a, j] = (mem_q[o, a, j] - m) / t_
        else:  # the memory does not learn: nothing to exponentiate
            for a in range(nw):
                x[4 + a, j] = 0.0


@compiled
def reward(dec: I64, d: int, always: U8, pr_p: F64, sp_p: F64, mem_p: F64, x: F64,
           crit: I64, cond: U8, since: I64, th: float, t: int) -> None:
    """The second half of a reward (after ``x = exp(x)``): the new probabilities and the
    turns to criterion of the decision's particle (``crit[block, i]``: defined, -,
    correct action)."""
    size = x.shape[1]
    o, i, proc = dec[d, 2], dec[d, 4], dec[d, 5]
    nw = mem_p.shape[1]
    for j in range(size):
        e0, e1 = x[0, j], x[1, j]
        s = e0 + e1
        pr_p[i, 0, j], pr_p[i, 1, j] = e0 / s, e1 / s
        e0, e1 = x[2, j], x[3, j]
        s = e0 + e1
        sp_p[i, 0, j], sp_p[i, 1, j] = e0 / s, e1 / s
        if proc == _MEMORIZE or always[j]:
            s = x[4, j]
            for a in range(1, nw):
                s = s + x[4 + a, j]
            for a in range(nw):
                mem_p[o, a, j] = x[4 + a, j] / s
        for blk in range(2):
            if not crit[blk, i, 0]:
                continue
            p = pr_p if blk == 0 else sp_p
            new = p[i, crit[blk, i, 2], j] > th
            if new and not cond[blk, i, j]:
                since[blk, i, j] = t
            cond[blk, i, j] = new


@compiled_with_numpy
def program(groups: I64, r_val: F64, r_turn: I64, dec: I64, dr: F64, alpha: F64, tau: F64,
            rthr: F64, always: U8, pr_q: F64, pr_p: F64, sp_q: F64, sp_p: F64, mem_q: F64,
            mem_p: F64, ndiv: I64, first: I64, bits: U8, rp_all: F64, ver_all: U8,
            hdp: F64, crit: I64, cond: U8, since: I64, th: float, x: F64, h_pr: F64,
            h_sp: F64, h_mem: F64) -> None:
    """The whole program on one block of sets: every (decisions, reward) group through
    :func:`turn`, numpy's ``exp`` and :func:`reward`; the tables (q, p) after each reward
    into ``h_*`` where they have rows."""
    for g in range(groups.shape[0]):
        d0, d1, k = groups[g, 0], groups[g, 1], groups[g, 2]
        r = r_val[k] if k >= 0 else 0.0
        turn(dec, dr, d0, d1, alpha, tau, rthr, always, pr_q, pr_p, sp_q, sp_p, mem_q, mem_p,
             ndiv, first, bits, rp_all, ver_all, hdp, k, r, x)
        if k < 0:
            continue
        with numba.objmode():
            np.exp(x, out=x)
        reward(dec, d1 - 1, always, pr_p, sp_p, mem_p, x, crit, cond, since, th, r_turn[k])
        if h_pr.shape[0]:
            h_pr[k, 0], h_pr[k, 1] = pr_q, pr_p
            h_sp[k, 0], h_sp[k, 1] = sp_q, sp_p
            h_mem[k, 0], h_mem[k, 1] = mem_q, mem_p
