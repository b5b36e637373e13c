"""Compiled loops of the switching batch kernel (see :mod:`.switching`).

State, in lanes of :data:`~.lanes.LANES` sets (:mod:`.lanes`), each array flat (see
:mod:`.stepwise_loops` for why): ``lane`` ``(lane, L_*, set)`` the set's parameters, the
last decision's divergence bits and recall check, scratch of the memory softmax;
``lint`` ``(lane, I_*, set)`` divergences and the first divergence turn; ``part``
``(lane, particle, P_*, set)`` the process and speech rows (q, p) and criterion flags,
``pint`` ``(lane, particle, T_*, set)`` criterion turns; ``mem`` ``(lane, object,
2 words, set)`` the memory rows (q of every word, then p).

A turn is three passes over a lane's sets: :func:`decide` (divergences, recall check),
:func:`learn` (eq. (1) and (2) on process and speech, turns to criterion) and, for the
paper's world of three words, :func:`memory3` (eq. (1) and (2) on the memory row); in a
world of another size :func:`memory` and :func:`memory_softmax`, a few passes over the
lane. (A helper that takes arrays cannot be inlined into such a loop: numba counts
references to its arrays in every iteration, which stops vectorisation.) Numbers follow
the scalar learner's
order of operations, normalised by one reciprocal of the row's sum and with
:func:`.vexp.vexp` (see :mod:`.stepwise_loops`).
"""

from __future__ import annotations

from typing import Any, Final

import numpy as np
import numpy.typing as npt

from dalog.learners.batch._jit import at, compiled, diverges2
from dalog.learners.batch._stepwise_loops import block, pick2, pick3, soft2, soft3
from dalog.learners.batch.lanes import LANES
from dalog.learners.batch.vexp import vexp

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
U8 = npt.NDArray[np.uint8]
Draw = Any  # float (one draw for every set) or F64 (one per set of the lane)

L_ALPHA, L_TAU, L_RTHR, L_ALWAYS, L_LEARN, L_DIV, L_RP, L_VER, L_MX, L_SM = range(10)
NL: Final = 10
I_NDIV, I_FIRST = 0, 1
NI: Final = 2
P_PQ, P_PP, P_SQ, P_SP, P_COND = 0, 2, 4, 6, 8
NP: Final = 10
T_SINCE = 0
NT: Final = 2

_NOD = 0
_SHAKE = 1
_MEMORIZE = 0
_RECALL = 1
_L = LANES


@compiled
def decide(proc: int, mc: int, sp: int, w: int, nw: int, turn_no: int, d_pr: Draw,
           d_sp: Draw, lane: F64, lint: I64, part: F64, mem: F64) -> None:
    """A decision's divergences (process, speech, motion) and recall check on one lane
    (``part``, ``mem``: the blocks of its particle and object; ``w`` the heard word)."""
    recall = proc == _RECALL
    other = mc != _NOD  # after memorize the motion is nod
    heard = mem[(nw + w) * _L:(nw + w + 1) * _L]  # a view: j alone indexes it, never
    # a sum numba would have to wrap around if negative (that defeats vectorisation)
    for j in range(_L):
        p0, p1 = part[(P_PP + 0) * _L + j], part[(P_PP + 1) * _L + j]
        s0, s1 = part[(P_SP + 0) * _L + j], part[(P_SP + 1) * _L + j]
        x = heard[j]
        v = x > lane[L_RTHR * _L + j]
        dv = diverges2(p0, p1, at(d_pr, j), proc, 0)
        dv |= diverges2(s0, s1, at(d_sp, j), sp, 0) << 1
        dv |= (((_NOD if v else _SHAKE) != mc) if recall else other) << 2
        lane[L_RP * _L + j] = x if recall else np.nan
        lane[L_VER * _L + j] = v & recall
        hit = dv != 0
        lint[I_NDIV * _L + j] += hit
        f = lint[I_FIRST * _L + j]
        lint[I_FIRST * _L + j] = turn_no if hit & (f < 0) else f
        lane[L_DIV * _L + j] = dv


@compiled
def learn(proc: int, sp: int, r: float, t: int, lane: F64, part: F64, pint: I64, crit: I64,
          th: float) -> None:
    """Reward ``r`` (turn ``t``) of the decision just checked, on one lane: process and
    speech of the particle learn ``r``; their turns to criterion follow (``crit[block]``:
    defined, -, correct action of the particle)."""
    p_def, p_ok, s_def, s_ok = crit[0, 0] != 0, crit[0, 2], crit[1, 0] != 0, crit[1, 2]
    for j in range(_L):
        a_, t_ = lane[L_ALPHA * _L + j], lane[L_TAU * _L + j]
        q0, q1 = part[(P_PQ + 0) * _L + j], part[(P_PQ + 1) * _L + j]
        v0, v1 = part[(P_SQ + 0) * _L + j], part[(P_SQ + 1) * _L + j]
        q = pick2(q0, q1, proc)
        q = q + a_ * (r - q)
        q0, q1 = (q if proc == 0 else q0), (q if proc == 1 else q1)
        part[(P_PQ + 0) * _L + j], part[(P_PQ + 1) * _L + j] = q0, q1
        n0, n1 = soft2(q0, q1, t_)
        part[(P_PP + 0) * _L + j], part[(P_PP + 1) * _L + j] = n0, n1
        v = pick2(v0, v1, sp)
        v = v + a_ * (r - v)
        v0, v1 = (v if sp == 0 else v0), (v if sp == 1 else v1)
        part[(P_SQ + 0) * _L + j], part[(P_SQ + 1) * _L + j] = v0, v1
        m0, m1 = soft2(v0, v1, t_)
        part[(P_SP + 0) * _L + j], part[(P_SP + 1) * _L + j] = m0, m1
        new = p_def & (pick2(n0, n1, p_ok) > th)
        was = part[P_COND * _L + j] != 0.0
        since = pint[T_SINCE * _L + j]
        pint[T_SINCE * _L + j] = t if new & (not was) else since
        part[P_COND * _L + j] = new
        new = s_def & (pick2(m0, m1, s_ok) > th)
        was = part[(P_COND + 1) * _L + j] != 0.0
        since = pint[(T_SINCE + 1) * _L + j]
        pint[(T_SINCE + 1) * _L + j] = t if new & (not was) else since
        part[(P_COND + 1) * _L + j] = new


@compiled
def memory(proc: int, mc: int, w: int, r: float, lane: F64, mem: F64) -> None:
    """The memory's heard word ``w`` learns ``r`` (``-r`` after a shake) where the set
    learns (``L_LEARN``: after memorize, or always); its softmax is
    :func:`memory_softmax`."""
    rm = -r if mc == _SHAKE else r
    all_learn = proc == _MEMORIZE
    word = mem[w * _L:(w + 1) * _L]  # a view (see decide)
    for j in range(_L):
        a_ = lane[L_ALPHA * _L + j]
        lr = all_learn | (lane[L_ALWAYS * _L + j] != 0.0)
        x = word[j]
        word[j] = x + a_ * (rm - x) if lr else x
        lane[L_LEARN * _L + j] = lr


@compiled
def memory3(proc: int, mc: int, w: int, r: float, lane: F64, mem: F64) -> None:
    """:func:`memory` and :func:`memory_softmax` in one pass, for a world of three words
    (two ``exp``, :func:`.stepwise_loops.soft3`)."""
    rm = -r if mc == _SHAKE else r
    all_learn = proc == _MEMORIZE
    for j in range(_L):
        a_, t_ = lane[L_ALPHA * _L + j], lane[L_TAU * _L + j]
        lr = all_learn | (lane[L_ALWAYS * _L + j] != 0.0)
        q0, q1, q2 = mem[j], mem[_L + j], mem[2 * _L + j]
        p0, p1, p2 = mem[3 * _L + j], mem[4 * _L + j], mem[5 * _L + j]
        q = pick3(q0, q1, q2, w)
        q = q + a_ * (rm - q)
        n0, n1, n2 = (q if w == 0 else q0), (q if w == 1 else q1), (q if w == 2 else q2)
        e0, e1, e2 = soft3(n0, n1, n2, t_)
        mem[j], mem[_L + j], mem[2 * _L + j] = (n0 if lr else q0), (n1 if lr else q1), (
            n2 if lr else q2)
        mem[3 * _L + j], mem[4 * _L + j], mem[5 * _L + j] = (e0 if lr else p0), (
            e1 if lr else p1), (e2 if lr else p2)


@compiled
def memory_softmax(nw: int, lane: F64, mem: F64, ex: F64) -> None:
    """Eq. (2) on the memory row of one lane's object block ``mem`` where the set learned
    (``L_LEARN``): the maximum, the exponentials summed left to right, one reciprocal of
    the sum; ``ex`` ``(nw * LANES,)`` scratch."""
    mx, sm = lane[L_MX * _L:(L_MX + 1) * _L], lane[L_SM * _L:(L_SM + 1) * _L]
    tau, learn = lane[L_TAU * _L:(L_TAU + 1) * _L], lane[L_LEARN * _L:(L_LEARN + 1) * _L]
    for j in range(_L):
        mx[j] = mem[j]
    for a in range(1, nw):
        q = mem[a * _L:(a + 1) * _L]
        for j in range(_L):
            mx[j] = max(mx[j], q[j])
    for a in range(nw):
        q, e_a = mem[a * _L:(a + 1) * _L], ex[a * _L:(a + 1) * _L]
        for j in range(_L):
            e = vexp((q[j] - mx[j]) / tau[j])
            e_a[j] = e
            s = sm[j]
            sm[j] = e if a == 0 else s + e
    for j in range(_L):
        sm[j] = 1.0 / sm[j]
    for a in range(nw):
        p, e_a = mem[(nw + a) * _L:(nw + a + 1) * _L], ex[a * _L:(a + 1) * _L]
        for j in range(_L):
            old = p[j]
            p[j] = e_a[j] * sm[j] if learn[j] != 0.0 else old


@compiled
def program(groups: I64, r_val: F64, r_turn: I64, dec: I64, dr: F64, dbase: int,
            n: int, n_obj: int, nw: int, any_always: bool, lane: F64, lint: I64,
            part: F64, pint: I64, mem: F64, ex: F64, crit: I64, th: float, bits: U8,
            rp_all: F64, ver_all: U8, hdp: F64, h_pr: F64, h_sp: F64, h_mem: F64) -> None:
    """A segment of the program (``groups``: (first decision, end, reward); draws ``dr``
    ``(decisions, 2, 1 or sets)`` from decision ``dbase`` on) on every lane, each lane
    through every turn of the segment in turn; per decision and history arrays where
    they have rows."""
    shared = dr.shape[2] == 1
    lanes = lint.shape[0] // (NI * _L)
    for c in range(lanes):
        lo = c * _L
        lv, li = block(lane, c, NL), block(lint, c, NI)
        for g in range(groups.shape[0]):
            d0, d1, k = groups[g, 0], groups[g, 1], groups[g, 2]
            for d in range(d0, d1):
                o, w, i = dec[d, 2], dec[d, 3], dec[d, 4]
                proc, mc, sp, turn_no = dec[d, 5], dec[d, 6], dec[d, 7], dec[d, 0]
                pv, tv = block(part, c * n + i, NP), block(pint, c * n + i, NT)
                mv = block(mem, c * n_obj + o, 2 * nw)
                dd = d - dbase
                if hdp.shape[0]:
                    for a in range(2):
                        for j in range(_L):
                            hdp[d, a, c, j] = pv[(P_PP + a) * _L + j]
                            hdp[d, 2 + a, c, j] = pv[(P_SP + a) * _L + j]
                if shared:
                    decide(proc, mc, sp, w, nw, turn_no, dr[dd, 0, 0], dr[dd, 1, 0], lv, li,
                           pv, mv)
                else:
                    decide(proc, mc, sp, w, nw, turn_no, dr[dd, 0, lo:lo + _L],
                           dr[dd, 1, lo:lo + _L], lv, li, pv, mv)
                if bits.shape[0]:
                    for j in range(_L):
                        bits[d, lo + j] = int(lv[L_DIV * _L + j])
                        rp_all[d, lo + j] = lv[L_RP * _L + j]
                        ver_all[d, lo + j] = int(lv[L_VER * _L + j])
                if d == d1 - 1 and k >= 0:
                    r = r_val[k]
                    learn(proc, sp, r, r_turn[k], lv, pv, tv, crit[:, i], th)
                    if nw == 3:
                        memory3(proc, mc, w, r, lv, mv)
                    else:
                        memory(proc, mc, w, r, lv, mv)
                        if proc == _MEMORIZE or any_always:
                            memory_softmax(nw, lv, mv, ex)
                    if h_pr.shape[0]:
                        history(k, c, n, n_obj, nw, part, mem, h_pr, h_sp, h_mem)


@compiled
def history(k: int, c: int, n: int, n_obj: int, nw: int, part: F64, mem: F64, h_pr: F64,
            h_sp: F64, h_mem: F64) -> None:
    """Lane ``c``'s tables after reward ``k`` into ``h_*`` ``(reward, q/p, row, action,
    set)``."""
    lo = c * _L
    for i in range(n):
        pb = block(part, c * n + i, NP)
        for h in range(2):
            for a in range(2):
                for j in range(_L):
                    h_pr[k, h, i, a, lo + j] = pb[(P_PQ + 2 * h + a) * _L + j]
                    h_sp[k, h, i, a, lo + j] = pb[(P_SQ + 2 * h + a) * _L + j]
    for o in range(n_obj):
        mb = block(mem, c * n_obj + o, 2 * nw)
        for h in range(2):
            for a in range(nw):
                for j in range(_L):
                    h_mem[k, h, o, a, lo + j] = mb[(h * nw + a) * _L + j]
