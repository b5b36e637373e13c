"""Compiled loops of the stepwise batch kernel (see :mod:`.stepwise` for the layout).

Tables are *effective rows*: motion/speech ``(particle, belief, action, set)``, so that a
decision uses row ``(i, belief)`` in every set whether or not the set has split
particle ``i`` (unsplit, both belief rows hold the parent's numbers; split, they are the
``_yes``/``_no`` children). A split parent's frozen numbers are kept aside. Each loop
follows the scalar learner's order of operations (``q + alpha * (r - q)``; softmax
``exp((q - max) / tau)`` summed left to right; sampling by sequential cumulative sums).
"""

from __future__ import annotations

import numba
import numpy as np
import numpy.typing as npt

from dalog.learners.batch.jit import compiled, compiled_with_numpy, diverges2, diverges3

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
U8 = npt.NDArray[np.uint8]

_SHAKE = 1


@compiled
def turn(dec: I64, dr: F64, dbase: int, d0: int, d1: int, alpha: F64, tau: F64,
         thr: F64, flags: U8, nw: int, mo_q: F64, mo_p: F64, sp_q: F64, sp_p: F64,
         mem_q: F64, mem_p: F64, split: U8, rd: U8, policy: I64, ndiv: I64, first: I64,
         bits: U8, hdp: F64, hds: I64, k: int, r: float, t: int, det: U8, dprob: F64,
         x: F64) -> int:
    """Decisions ``d0..d1-1`` (divergences; history if ``hdp``/``hds`` have rows), then,
    if ``k >= 0``, the first half of reward ``k``: eq. (1) on the last decision's motion,
    speech and memory rows, scaffolding detection (``det``, ``dprob``, ``rd``,
    ``policy``) and the softmax arguments ``(q - max) / tau`` into ``x``. Returns the
    number of sets that detected (split) on this reward."""
    size = alpha.shape[0]
    step = 0 if dr.shape[2] == 1 else 1
    pair = i = b = mo = sp = 0
    for d in range(d0, d1):
        pair = dec[d, 2] * nw + dec[d, 3]
        i, b, mo, sp = dec[d, 4], dec[d, 5], dec[d, 6], dec[d, 7]
        dd = d - dbase
        turn_no = dec[d, 0]
        keep = bits.shape[0] > 0
        for j in range(size):
            sj = j * step
            div = diverges2(mem_p[pair, 0, j], mem_p[pair, 1, j], dr[dd, 0, sj], b,
                            flags[1, j])
            div |= diverges3(mo_p[i, b, 0, j], mo_p[i, b, 1, j], mo_p[i, b, 2, j],
                             dr[dd, 1, sj], mo) << 1
            div |= diverges2(sp_p[i, b, 0, j], sp_p[i, b, 1, j], dr[dd, 2, sj], sp, 0) << 2
            hit = div != 0
            ndiv[j] += hit
            first[j] = turn_no if hit and first[j] < 0 else first[j]
            if keep:
                bits[d, j] = div
        if hdp.shape[0]:
            n = split.shape[1]
            for j in range(size):
                hdp[d, 0, j], hdp[d, 1, j] = mem_p[pair, 0, j], mem_p[pair, 1, j]
                for a in range(3):
                    hdp[d, 2 + a, j] = mo_p[i, b, a, j]
                hdp[d, 5, j], hdp[d, 6, j] = sp_p[i, b, 0, j], sp_p[i, b, 1, j]
                hds[d, 0, j] = pair
                hds[d, 1, j] = n + 2 * i + b if split[0, i, j] else i
                hds[d, 2, j] = n + 2 * i + b if split[1, i, j] else i
    if k < 0:
        return 0
    neg = r < 0.0
    tg = 0 if (-r if mo == _SHAKE else r) > 0.0 else 1
    detected = 0
    for j in range(size):  # detection uses the decision's (not yet updated) probabilities
        pm, ps = mo_p[i, b, mo, j], sp_p[i, b, sp, j]
        dm = neg & (split[0, i, j] == 0) & (pm > thr[j])
        ds = neg & (split[1, i, j] == 0) & (ps > thr[j])
        det[0, j], det[1, j] = dm, ds
        dprob[0, j], dprob[1, j] = pm, ps
        detected += dm | ds
    if detected:
        for j in range(size):
            if (det[0, j] or det[1, j]) and not rd[j]:
                rd[j] = 1  # reward-driven from this turn on
                policy[j] = t
    for j in range(size):  # motion learns r
        q = mo_q[i, b, mo, j]
        mo_q[i, b, mo, j] = q + alpha[j] * (r - q)
        q0, q1, q2 = mo_q[i, b, 0, j], mo_q[i, b, 1, j], mo_q[i, b, 2, j]
        m = max(max(q0, q1), q2)
        t_ = tau[j]
        x[0, j], x[1, j], x[2, j] = (q0 - m) / t_, (q1 - m) / t_, (q2 - m) / t_
    for j in range(size):  # speech learns r
        q = sp_q[i, b, sp, j]
        sp_q[i, b, sp, j] = q + alpha[j] * (r - q)
        q0, q1 = sp_q[i, b, 0, j], sp_q[i, b, 1, j]
        m = max(q0, q1)
        t_ = tau[j]
        x[3, j], x[4, j] = (q0 - m) / t_, (q1 - m) / t_
    # memorization policy (the new policy applies from the detecting turn on):
    # always_consistent: consistent learns +1; reward_driven: the target learns +1
    # (and the other -1 under memory_update = both)
    for j in range(size):
        a_ = alpha[j]
        c0, c1 = mem_q[pair, 0, j], mem_q[pair, 1, j]
        qt = c0 if tg == 0 else c1
        qo = c1 if tg == 0 else c0
        up_t = qt + a_ * (1.0 - qt)
        down_o = qo + a_ * (-1.0 - qo) if flags[2, j] else qo
        driven = rd[j] != 0
        n0 = (up_t if tg == 0 else down_o) if driven else c0 + a_ * (1.0 - c0)
        n1 = (up_t if tg == 1 else down_o) if driven else c1
        mem_q[pair, 0, j], mem_q[pair, 1, j] = n0, n1
        m = max(n0, n1)
        t_ = tau[j]
        x[5, j], x[6, j] = (n0 - m) / t_, (n1 - m) / t_
    return detected


@compiled
def reward(dec: I64, d: int, nw: int, flags: U8, mo_q: F64, mo_p: F64, sp_q: F64,
           sp_p: F64, mem_p: F64, fmo_q: F64, fmo_p: F64, fsp_q: F64, fsp_p: F64,
           split: U8, split_turn: I64, split_prob: F64, det: U8, dprob: F64, x: F64,
           crit: I64, cond: U8, since: I64, th: float, t: int, detected: int) -> None:
    """The second half of a reward (after ``x = exp(x)``): the new probabilities, the
    unsplit sibling row, splits (if any set ``detected``), and turns to criterion of the
    decision's particle.

    ``crit[block, i]``: (defined, required, parent's, ``_yes``'s, ``_no``'s correct
    action) of particle ``i``."""
    size = x.shape[1]
    pair = dec[d, 2] * nw + dec[d, 3]
    i, b = dec[d, 4], dec[d, 5]
    o = 1 - b
    for j in range(size):  # motion: the new probabilities; the unsplit sibling mirrors
        e0, e1, e2 = x[0, j], x[1, j], x[2, j]
        s = e0 + e1
        s = s + e2
        p0, p1, p2 = e0 / s, e1 / s, e2 / s
        mo_p[i, b, 0, j], mo_p[i, b, 1, j], mo_p[i, b, 2, j] = p0, p1, p2
        u = split[0, i, j] == 0
        mo_p[i, o, 0, j] = p0 if u else mo_p[i, o, 0, j]
        mo_p[i, o, 1, j] = p1 if u else mo_p[i, o, 1, j]
        mo_p[i, o, 2, j] = p2 if u else mo_p[i, o, 2, j]
        mo_q[i, o, 0, j] = mo_q[i, b, 0, j] if u else mo_q[i, o, 0, j]
        mo_q[i, o, 1, j] = mo_q[i, b, 1, j] if u else mo_q[i, o, 1, j]
        mo_q[i, o, 2, j] = mo_q[i, b, 2, j] if u else mo_q[i, o, 2, j]
    for j in range(size):  # speech
        e0, e1 = x[3, j], x[4, j]
        s = e0 + e1
        p0, p1 = e0 / s, e1 / s
        sp_p[i, b, 0, j], sp_p[i, b, 1, j] = p0, p1
        u = split[1, i, j] == 0
        sp_p[i, o, 0, j] = p0 if u else sp_p[i, o, 0, j]
        sp_p[i, o, 1, j] = p1 if u else sp_p[i, o, 1, j]
        sp_q[i, o, 0, j] = sp_q[i, b, 0, j] if u else sp_q[i, o, 0, j]
        sp_q[i, o, 1, j] = sp_q[i, b, 1, j] if u else sp_q[i, o, 1, j]
    for j in range(size):  # memory
        e0, e1 = x[5, j], x[6, j]
        s = e0 + e1
        mem_p[pair, 0, j], mem_p[pair, 1, j] = e0 / s, e1 / s
    if detected:
        for j in range(size):
            if det[0, j]:
                _split(mo_q, mo_p, fmo_q, fmo_p, i, b, j, flags[0, j], 1.0 / 3.0)
                split[0, i, j] = 1
                split_turn[0, i, j] = t
                split_prob[0, i, j] = dprob[0, j]
            if det[1, j]:
                _split(sp_q, sp_p, fsp_q, fsp_p, i, b, j, flags[0, j], 0.5)
                split[1, i, j] = 1
                split_turn[1, i, j] = t
                split_prob[1, i, j] = dprob[1, j]
    for blk in range(2):
        if not crit[blk, i, 0]:
            continue
        p = mo_p if blk == 0 else sp_p
        cp, cy, cn = crit[blk, i, 2], crit[blk, i, 3], crit[blk, i, 4]
        required = crit[blk, i, 1] != 0
        for j in range(size):
            kids = p[i, 0, cy, j] > th and p[i, 1, cn, j] > th
            parent = (not required) and p[i, 0, cp, j] > th
            new = kids if split[blk, i, j] else parent
            since[blk, i, j] = t if new and not cond[blk, i, j] else since[blk, i, j]
            cond[blk, i, j] = new


@compiled
def _split(q: F64, p: F64, fq: F64, fp: F64, i: int, b: int, j: int, zero: int,
           uniform: float) -> None:
    """Set ``j`` splits particle ``i``: the parent (row ``(i, b)`` after this turn's
    update) is frozen aside; its children start as copies (already mirrored), or at 0."""
    for a in range(q.shape[2]):
        fq[i, a, j] = q[i, b, a, j]
        fp[i, a, j] = p[i, b, a, j]
        if zero:
            for c in range(2):
                q[i, c, a, j] = 0.0
                p[i, c, a, j] = uniform


@compiled
def tables(mo_q: F64, mo_p: F64, sp_q: F64, sp_p: F64, fmo_q: F64, fmo_p: F64,
           fsp_q: F64, fsp_p: F64, split: U8, out_mo: F64, out_sp: F64, vis: U8) -> None:
    """The motion/speech tables in the learner's row layout (:func:`state_keys`: the
    particles, then ``_yes``/``_no`` of each): ``out_mo``/``out_sp`` ``(2, 3n, actions,
    set)`` for (q, p), ``vis`` ``(2, 3n, set)`` the rows a QSnapshot shows."""
    n, size = split.shape[1], split.shape[2]
    for blk in range(2):
        q, p = (mo_q, mo_p) if blk == 0 else (sp_q, sp_p)
        fq, fp = (fmo_q, fmo_p) if blk == 0 else (fsp_q, fsp_p)
        out = out_mo if blk == 0 else out_sp
        acts = q.shape[2]
        for i in range(n):
            for j in range(size):
                s = split[blk, i, j]
                vis[blk, i, j] = 1
                vis[blk, n + 2 * i, j] = s
                vis[blk, n + 2 * i + 1, j] = s
                for a in range(acts):
                    out[0, i, a, j] = fq[i, a, j] if s else q[i, 0, a, j]
                    out[1, i, a, j] = fp[i, a, j] if s else p[i, 0, a, j]
                    for c in range(2):
                        out[0, n + 2 * i + c, a, j] = q[i, c, a, j]
                        out[1, n + 2 * i + c, a, j] = p[i, c, a, j]


@compiled_with_numpy
def program(groups: I64, r_val: F64, r_turn: I64, dec: I64, dr: F64, alpha: F64, tau: F64,
            thr: F64, flags: U8, nw: int, mo_q: F64, mo_p: F64, sp_q: F64, sp_p: F64,
            mem_q: F64, mem_p: F64, fmo_q: F64, fmo_p: F64, fsp_q: F64, fsp_p: F64,
            split: U8, split_turn: I64, split_prob: F64, rd: U8, policy: I64, ndiv: I64,
            first: I64, bits: U8, hdp: F64, hds: I64, crit: I64, cond: U8, since: I64,
            th: float, det: U8, dprob: F64, x: F64, out_mo: F64, out_sp: F64, vis: U8,
            h_mem: F64, h_mo: F64, h_sp: F64, h_vis: U8) -> None:
    """The whole program on one block of sets: every (decisions, reward) group of
    ``groups`` through :func:`turn`, numpy's ``exp`` and :func:`reward`; the tables after
    each reward into ``h_*`` where they have rows; the final tables into ``out_*``."""
    for g in range(groups.shape[0]):
        d0, d1, k = groups[g, 0], groups[g, 1], groups[g, 2]
        r = r_val[k] if k >= 0 else 0.0
        t = r_turn[k] if k >= 0 else 0
        detected = turn(dec, dr, 0, d0, d1, alpha, tau, thr, flags, nw, mo_q, mo_p, sp_q,
                        sp_p, mem_q, mem_p, split, rd, policy, ndiv, first, bits, hdp, hds, k,
                        r, t, det, dprob, x)
        if k < 0:
            continue
        with numba.objmode():
            np.exp(x, out=x)
        reward(dec, d1 - 1, nw, flags, mo_q, mo_p, sp_q, sp_p, mem_p, fmo_q, fmo_p, fsp_q,
               fsp_p, split, split_turn, split_prob, det, dprob, x, crit, cond, since, th, t,
               detected)
        if h_mo.shape[0]:
            tables(mo_q, mo_p, sp_q, sp_p, fmo_q, fmo_p, fsp_q, fsp_p, split, out_mo, out_sp,
                   vis)
            h_mem[k, 0] = mem_q
            h_mem[k, 1] = mem_p
            h_mo[k] = out_mo
            h_sp[k] = out_sp
            h_vis[k] = vis
    tables(mo_q, mo_p, sp_q, sp_p, fmo_q, fmo_p, fsp_q, fsp_p, split, out_mo, out_sp, vis)
