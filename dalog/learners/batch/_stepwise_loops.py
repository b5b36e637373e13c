"""Compiled loops of the stepwise batch kernel (see :mod:`.stepwise`).

State, in lanes of :data:`~.lanes.LANES` sets (:mod:`.lanes`), each array flat:

* ``lane`` ``(lane, L_*, set)`` floats: the set's parameters and flags, its policy bit,
  the last decision's divergence bits and detections; ``lint`` ``(lane, I_*, set)``:
  policy turn, divergences, first divergence turn.
* ``part`` ``(lane, particle, P_*, set)`` floats: a particle's motion and speech rows as
  *effective rows* (row ``(belief, action)``: a decision uses the row of its belief in
  every set whether or not the set has split the particle; unsplit, both belief rows hold
  the parent's numbers, split, they are the ``_yes``/``_no`` children), the frozen parent
  rows, split and criterion flags, split probabilities; ``pint`` ``(lane, particle, T_*,
  set)``: criterion and split turns.
* ``mem`` ``(lane, pair, M_*, set)``: the memory rows (q and p).

A turn is a few passes over a lane's sets: :func:`decide` (divergences, scaffolding
detection, the policy change), then :func:`learn` (eq. (1) and (2) on motion, speech and
memory, the unsplit sibling row, turns to criterion), each loop small enough that its
values stay in registers; rows that a loop writes are addressed at offsets that are
constants from the particle's (the pair's, the lane's) block, so that LLVM proves them
independent and vectorises the loop without run-time overlap checks. Values are loaded
before any choice (``old = x[k]; x[k] = new if c else old``: numba would make ``new if c
else x[k]`` a conditional load, which stops vectorisation).

Numbers follow the scalar learner's order of operations (``q + alpha * (r - q)``;
``exp((q - max) / tau)`` summed left to right), except that a row is normalised by one
reciprocal of its sum (``e * (1 / s)``, within an ulp of ``e / s``; exact for the row's
maximum, whose ``e`` is 1) and ``exp`` is :func:`.vexp.vexp` (within an ulp of libm's).
"""

from __future__ import annotations

from typing import Any, Final, TypeVar

import numpy as np
import numpy.typing as npt

from dalog.learners.batch._jit import at, compiled, diverges2, diverges3, inlined
from dalog.learners.batch.lanes import LANES
from dalog.learners.batch.vexp import vexp

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
U8 = npt.NDArray[np.uint8]
Draw = Any  # float (one draw for every set) or F64 (one per set of the lane)
A = TypeVar("A", bound=npt.NDArray[Any])

# lane fields
L_ALPHA, L_TAU, L_THR, L_ZERO, L_GREEDY, L_BOTH = 0, 1, 2, 3, 4, 5
L_RD, L_DIV, L_DET, L_PM, L_PS = 6, 7, 8, 9, 10
NL: Final = 11
I_POLICY, I_NDIV, I_FIRST = 0, 1, 2
NI: Final = 3
# particle fields: motion q/p (belief, action) at 3b + a, speech q/p at 2b + a, the frozen
# parent rows, split / criterion flags and split probabilities (motion, speech)
P_MQ, P_MP, P_SQ, P_SP = 0, 6, 12, 16
P_FMQ, P_FMP, P_FSQ, P_FSP = 20, 23, 26, 28
P_SPLIT, P_COND, P_PROB = 30, 32, 34
NP: Final = 36
T_SINCE, T_SPLIT = 0, 2
NT: Final = 4
# memory fields
M_Q, M_P = 0, 2
NM: Final = 4

_SHAKE = 1
_L = LANES
_U3 = 1.0 / 3.0  # softmax of a zero row of three actions (split_init = zero)
_U2 = 0.5


@inlined
def soft2(q0: float, q1: float, tau: float) -> tuple[float, float]:
    """Eq. (2) of two actions: one ``exp`` (the maximum's is exactly 1)."""
    hi0 = q0 >= q1
    e = vexp(((q1 - q0) if hi0 else (q0 - q1)) / tau)
    e0 = 1.0 if hi0 else e
    e1 = e if hi0 else 1.0
    rs = 1.0 / (e0 + e1)
    return e0 * rs, e1 * rs


@inlined
def soft3(q0: float, q1: float, q2: float, tau: float) -> tuple[float, float, float]:
    """Eq. (2) of three actions, summed left to right: two ``exp`` (the maximum's is
    exactly 1; with ties any maximum, whose ``exp`` is 1 as well)."""
    m = max(max(q0, q1), q2)
    top0, top1 = q0 == m, (q1 == m) & (q0 != m)
    x, y = (q1, q2) if top0 else ((q0, q2) if top1 else (q0, q1))
    ex, ey = vexp((x - m) / tau), vexp((y - m) / tau)
    e0 = 1.0 if top0 else ex
    e1 = ex if top0 else (1.0 if top1 else ey)
    e2 = ey if top0 | top1 else 1.0
    s = e0 + e1
    rs = 1.0 / (s + e2)
    return e0 * rs, e1 * rs, e2 * rs


@inlined
def pick3(x0: float, x1: float, x2: float, k: int) -> float:
    return x0 if k == 0 else (x1 if k == 1 else x2)


@inlined
def pick2(x0: float, x1: float, k: int) -> float:
    return x0 if k == 0 else x1


@inlined
def block(x: A, k: int, size: int) -> A:
    """Block ``k`` of ``size`` fields of lanes in a flat array (a view)."""
    return x[k * size * _L:(k + 1) * size * _L]  # type: ignore[return-value]


@compiled
def decide(b: int, mo: int, sp: int, r: float, t: int, turn_no: int, d_mem: Draw,
           d_mo: Draw, d_sp: Draw, lane: F64, lint: I64, part: F64, mem: F64) -> int:
    """A decision on one lane (``part``, ``mem``: the blocks of its particle and pair):
    divergences; then, when it is rewarded (``r`` of turn ``t``; 0 if not), scaffolding
    detection under the probabilities it was made with and the policy change. Returns how
    many sets detected (split) on it (their splits: :func:`splits`)."""
    neg = r < 0.0
    mp = part[(P_MP + 3 * b) * _L:(P_MP + 3 * b + 3) * _L]  # the rows of its belief (only
    sq = part[(P_SP + 2 * b) * _L:(P_SP + 2 * b + 2) * _L]  # read here)
    detected = 0
    for j in range(_L):
        c0, c1 = mem[(M_P + 0) * _L + j], mem[(M_P + 1) * _L + j]
        p0, p1, p2 = mp[j], mp[_L + j], mp[2 * _L + j]
        s0, s1 = sq[j], sq[_L + j]
        greedy = lane[L_GREEDY * _L + j] != 0.0
        dv = diverges2(c0, c1, at(d_mem, j), b, greedy)
        dv |= diverges3(p0, p1, p2, at(d_mo, j), mo) << 1
        dv |= diverges2(s0, s1, at(d_sp, j), sp, 0) << 2
        hit = dv != 0
        lint[I_NDIV * _L + j] += hit
        f = lint[I_FIRST * _L + j]
        lint[I_FIRST * _L + j] = turn_no if hit & (f < 0) else f
        lane[L_DIV * _L + j] = dv
        pm, ps = pick3(p0, p1, p2, mo), pick2(s0, s1, sp)
        thr = lane[L_THR * _L + j]
        dm = neg & (part[P_SPLIT * _L + j] == 0.0) & (pm > thr)
        ds = neg & (part[(P_SPLIT + 1) * _L + j] == 0.0) & (ps > thr)
        lane[L_DET * _L + j] = dm | (ds << 1)
        lane[L_PM * _L + j], lane[L_PS * _L + j] = pm, ps
        detected += dm | ds
        was = lane[L_RD * _L + j] != 0.0
        now = was | dm | ds
        pt = lint[I_POLICY * _L + j]
        lint[I_POLICY * _L + j] = t if now & (not was) else pt
        lane[L_RD * _L + j] = now
    return detected


@compiled
def learn(b: int, mo: int, sp: int, r: float, t: int, lane: F64, part: F64, pint: I64,
          mem: F64, crit: I64, th: float) -> None:
    """Reward ``r`` (turn ``t``) on one lane, after :func:`decide`: eq. (1) and (2) on
    motion and speech (written to the decision's belief row, and to the other one while
    the particle is unsplit) and their turns to criterion, then the memorization policy
    on the memory. ``crit[block]``: (defined, required, parent's, ``_yes``'s, ``_no``'s
    correct action) of the particle; turns to criterion are updated for the state after
    this turn's splits: split, the children (the new row and the other belief's row);
    splitting now, the fresh children; else the parent."""
    tg = 0 if (-r if mo == _SHAKE else r) > 0.0 else 1
    m_def, m_req, m_cp, m_cy, m_cn = (crit[0, 0] != 0, crit[0, 1] != 0, crit[0, 2],
                                      crit[0, 3], crit[0, 4])
    s_def, s_req, s_cp, s_cy, s_cn = (crit[1, 0] != 0, crit[1, 1] != 0, crit[1, 2],
                                      crit[1, 3], crit[1, 4])
    for j in range(_L):  # motion
        a_, t_ = lane[L_ALPHA * _L + j], lane[L_TAU * _L + j]
        um = part[P_SPLIT * _L + j] == 0.0
        dm = (int(lane[L_DET * _L + j]) & 1) != 0
        x0, x1, x2 = part[(P_MQ + 0) * _L + j], part[(P_MQ + 1) * _L + j], part[
            (P_MQ + 2) * _L + j]
        y0, y1, y2 = part[(P_MQ + 3) * _L + j], part[(P_MQ + 4) * _L + j], part[
            (P_MQ + 5) * _L + j]
        px0, px1, px2 = part[(P_MP + 0) * _L + j], part[(P_MP + 1) * _L + j], part[
            (P_MP + 2) * _L + j]
        py0, py1, py2 = part[(P_MP + 3) * _L + j], part[(P_MP + 4) * _L + j], part[
            (P_MP + 5) * _L + j]
        q0, q1, q2 = (y0, y1, y2) if b else (x0, x1, x2)
        o0, o1, o2 = (px0, px1, px2) if b else (py0, py1, py2)
        q = pick3(q0, q1, q2, mo)
        q = q + a_ * (r - q)
        q0, q1, q2 = (q if mo == 0 else q0), (q if mo == 1 else q1), (q if mo == 2 else q2)
        n0, n1, n2 = soft3(q0, q1, q2, t_)
        r0, r1 = (b == 0) | um, (b == 1) | um
        part[(P_MQ + 0) * _L + j] = q0 if r0 else x0
        part[(P_MQ + 1) * _L + j] = q1 if r0 else x1
        part[(P_MQ + 2) * _L + j] = q2 if r0 else x2
        part[(P_MQ + 3) * _L + j] = q0 if r1 else y0
        part[(P_MQ + 4) * _L + j] = q1 if r1 else y1
        part[(P_MQ + 5) * _L + j] = q2 if r1 else y2
        part[(P_MP + 0) * _L + j] = n0 if r0 else px0
        part[(P_MP + 1) * _L + j] = n1 if r0 else px1
        part[(P_MP + 2) * _L + j] = n2 if r0 else px2
        part[(P_MP + 3) * _L + j] = n0 if r1 else py0
        part[(P_MP + 4) * _L + j] = n1 if r1 else py1
        part[(P_MP + 5) * _L + j] = n2 if r1 else py2
        yb, nb = pick3(n0, n1, n2, m_cy), pick3(n0, n1, n2, m_cn)
        yo, no = pick3(o0, o1, o2, m_cy), pick3(o0, o1, o2, m_cn)
        kids = ((yb if b == 0 else yo) > th) & ((nb if b == 1 else no) > th)
        zero = lane[L_ZERO * _L + j] != 0.0
        fresh = (th < _U3) if zero else (yb > th) & (nb > th)
        parent = (not m_req) & (pick3(n0, n1, n2, m_cp) > th)
        new = m_def & (kids if not um else (fresh if dm else parent))
        was = part[P_COND * _L + j] != 0.0
        since = pint[T_SINCE * _L + j]
        pint[T_SINCE * _L + j] = t if new & (not was) else since
        part[P_COND * _L + j] = new
    for j in range(_L):  # speech
        a_, t_ = lane[L_ALPHA * _L + j], lane[L_TAU * _L + j]
        us = part[(P_SPLIT + 1) * _L + j] == 0.0
        ds = (int(lane[L_DET * _L + j]) & 2) != 0
        u0, u1 = part[(P_SQ + 0) * _L + j], part[(P_SQ + 1) * _L + j]
        v0, v1 = part[(P_SQ + 2) * _L + j], part[(P_SQ + 3) * _L + j]
        pu0, pu1 = part[(P_SP + 0) * _L + j], part[(P_SP + 1) * _L + j]
        pv0, pv1 = part[(P_SP + 2) * _L + j], part[(P_SP + 3) * _L + j]
        h0, h1 = (v0, v1) if b else (u0, u1)
        w0, w1 = (pu0, pu1) if b else (pv0, pv1)
        g = pick2(h0, h1, sp)
        g = g + a_ * (r - g)
        h0, h1 = (g if sp == 0 else h0), (g if sp == 1 else h1)
        m0, m1 = soft2(h0, h1, t_)
        e0, e1 = (b == 0) | us, (b == 1) | us
        part[(P_SQ + 0) * _L + j] = h0 if e0 else u0
        part[(P_SQ + 1) * _L + j] = h1 if e0 else u1
        part[(P_SQ + 2) * _L + j] = h0 if e1 else v0
        part[(P_SQ + 3) * _L + j] = h1 if e1 else v1
        part[(P_SP + 0) * _L + j] = m0 if e0 else pu0
        part[(P_SP + 1) * _L + j] = m1 if e0 else pu1
        part[(P_SP + 2) * _L + j] = m0 if e1 else pv0
        part[(P_SP + 3) * _L + j] = m1 if e1 else pv1
        yb, nb = pick2(m0, m1, s_cy), pick2(m0, m1, s_cn)
        yo, no = pick2(w0, w1, s_cy), pick2(w0, w1, s_cn)
        kids = ((yb if b == 0 else yo) > th) & ((nb if b == 1 else no) > th)
        zero = lane[L_ZERO * _L + j] != 0.0
        fresh = (th < _U2) if zero else (yb > th) & (nb > th)
        parent = (not s_req) & (pick2(m0, m1, s_cp) > th)
        new = s_def & (kids if not us else (fresh if ds else parent))
        was = part[(P_COND + 1) * _L + j] != 0.0
        since = pint[(T_SINCE + 1) * _L + j]
        pint[(T_SINCE + 1) * _L + j] = t if new & (not was) else since
        part[(P_COND + 1) * _L + j] = new
    # memorization policy (the new policy applies from the detecting turn on):
    # always_consistent: consistent learns +1; reward_driven: the target learns +1 (and
    # the other -1 under memory_update = both)
    for j in range(_L):
        a_, t_ = lane[L_ALPHA * _L + j], lane[L_TAU * _L + j]
        driven = lane[L_RD * _L + j] != 0.0
        both = lane[L_BOTH * _L + j] != 0.0
        k0, k1 = mem[(M_Q + 0) * _L + j], mem[(M_Q + 1) * _L + j]
        qt, qo = (k0 if tg == 0 else k1), (k1 if tg == 0 else k0)
        up_t = qt + a_ * (1.0 - qt)
        down_o = qo + a_ * (-1.0 - qo) if both else qo
        k0n = (up_t if tg == 0 else down_o) if driven else k0 + a_ * (1.0 - k0)
        k1n = (up_t if tg == 1 else down_o) if driven else k1
        mem[(M_Q + 0) * _L + j], mem[(M_Q + 1) * _L + j] = k0n, k1n
        mem[(M_P + 0) * _L + j], mem[(M_P + 1) * _L + j] = soft2(k0n, k1n, t_)


@compiled
def splits(b: int, t: int, lane: F64, part: F64, pint: I64) -> None:
    """The sets of a lane that detected on this turn split the particle: the parent
    (row ``b`` after this turn's update) is frozen aside; its children are already its
    copies (the unsplit sibling row mirrors), or start at 0."""
    for j in range(_L):
        det = int(lane[L_DET * _L + j])
        zero = lane[L_ZERO * _L + j] != 0.0
        for blk in range(2):
            if not (det >> blk) & 1:
                continue
            acts = 3 if blk == 0 else 2
            q, p = (P_MQ, P_MP) if blk == 0 else (P_SQ, P_SP)
            fq, fp = (P_FMQ, P_FMP) if blk == 0 else (P_FSQ, P_FSP)
            for a in range(acts):
                part[(fq + a) * _L + j] = part[(q + acts * b + a) * _L + j]
                part[(fp + a) * _L + j] = part[(p + acts * b + a) * _L + j]
                if zero:
                    for c in range(2):
                        part[(q + acts * c + a) * _L + j] = 0.0
                        part[(p + acts * c + a) * _L + j] = 1.0 / acts
            part[(P_SPLIT + blk) * _L + j] = 1.0
            part[(P_PROB + blk) * _L + j] = lane[(L_PM + blk) * _L + j]
            pint[(T_SPLIT + blk) * _L + j] = t


@compiled
def record(d: int, c: int, i: int, b: int, pair: int, n: int, part: F64, mem: F64,
           hdp: F64, hds: I64) -> None:
    """History: decision ``d``'s probabilities and the rows it used, for lane ``c``."""
    for j in range(_L):
        hdp[d, 0, c, j] = mem[(M_P + 0) * _L + j]
        hdp[d, 1, c, j] = mem[(M_P + 1) * _L + j]
        for a in range(3):
            hdp[d, 2 + a, c, j] = part[(P_MP + 3 * b + a) * _L + j]
        for a in range(2):
            hdp[d, 5 + a, c, j] = part[(P_SP + 2 * b + a) * _L + j]
        hds[d, 0, c, j] = pair
        for blk in range(2):
            split = part[(P_SPLIT + blk) * _L + j] != 0.0
            hds[d, 1 + blk, c, j] = n + 2 * i + b if split else i


@compiled
def tables(c: int, n: int, part: F64, out_mo: F64, out_sp: F64, vis: U8) -> None:
    """Lane ``c``'s motion/speech tables in the learner's row layout (``state_keys``: the
    particles, then ``_yes``/``_no`` of each): ``out_*[c]`` ``(q/p, 3n, actions, set)``,
    ``vis[c]`` ``(block, 3n, set)`` the rows a QSnapshot shows."""
    for i in range(n):
        pb = block(part, c * n + i, NP)
        for blk in range(2):
            out = out_mo if blk == 0 else out_sp
            acts = 3 if blk == 0 else 2
            for h in range(2):
                row = (P_MQ, P_MP)[h] if blk == 0 else (P_SQ, P_SP)[h]
                frozen = (P_FMQ, P_FMP)[h] if blk == 0 else (P_FSQ, P_FSP)[h]
                for a in range(acts):
                    for j in range(_L):
                        s = pb[(P_SPLIT + blk) * _L + j] != 0.0
                        yes = pb[(row + a) * _L + j]
                        out[c, h, i, a, j] = pb[(frozen + a) * _L + j] if s else yes
                        out[c, h, n + 2 * i, a, j] = yes
                        out[c, h, n + 2 * i + 1, a, j] = pb[(row + acts + a) * _L + j]
            for j in range(_L):
                s = pb[(P_SPLIT + blk) * _L + j] != 0.0
                vis[c, blk, i, j] = 1
                vis[c, blk, n + 2 * i, j] = s
                vis[c, blk, n + 2 * i + 1, j] = s


@compiled
def program(groups: I64, r_val: F64, r_turn: I64, dec: I64, dr: F64, dbase: int,
            nw: int, n: int, lane: F64, lint: I64, part: F64, pint: I64, mem: F64,
            bits: U8, crit: I64, th: float, hdp: F64, hds: I64, h_mem: F64, h_mo: F64,
            h_sp: F64, h_vis: U8, out_mo: F64, out_sp: F64, vis: U8) -> None:
    """A segment of the program (``groups``: (first decision, end, reward); draws ``dr``
    ``(decisions, 3, 1 or sets)`` from decision ``dbase`` on) on every lane, each lane
    through every turn of the segment in turn; history (``hdp``... with rows) and the
    tables after the segment into ``out_*``/``vis``."""
    shared = dr.shape[2] == 1
    lanes = lint.shape[0] // (NI * _L)
    for c in range(lanes):
        lo = c * _L
        lv, li = block(lane, c, NL), block(lint, c, NI)
        for g in range(groups.shape[0]):
            d0, d1, k = groups[g, 0], groups[g, 1], groups[g, 2]
            for d in range(d0, d1):
                pair = dec[d, 2] * nw + dec[d, 3]
                i, b, mo, sp, turn_no = dec[d, 4], dec[d, 5], dec[d, 6], dec[d, 7], dec[d, 0]
                pv, tv = block(part, c * n + i, NP), block(pint, c * n + i, NT)
                mv = block(mem, c * (mem.shape[0] // (lanes * NM * _L)) + pair, NM)
                dd = d - dbase
                if hdp.shape[0]:
                    record(d, c, i, b, pair, n, pv, mv, hdp, hds)
                rewarded = d == d1 - 1 and k >= 0
                r, t = (r_val[k], r_turn[k]) if rewarded else (0.0, 0)
                if shared:
                    hit = decide(b, mo, sp, r, t, turn_no, dr[dd, 0, 0], dr[dd, 1, 0],
                                 dr[dd, 2, 0], lv, li, pv, mv)
                else:
                    hit = decide(b, mo, sp, r, t, turn_no, dr[dd, 0, lo:lo + _L],
                                 dr[dd, 1, lo:lo + _L], dr[dd, 2, lo:lo + _L], lv, li, pv, mv)
                if rewarded:
                    learn(b, mo, sp, r, t, lv, pv, tv, mv, crit[:, i], th)
                    if hit:
                        splits(b, t, lv, pv, tv)
                if bits.shape[0]:
                    for j in range(_L):
                        bits[d, lo + j] = int(lv[L_DIV * _L + j])
            if k >= 0 and h_mo.shape[0]:
                tables(c, n, part, out_mo, out_sp, vis)
                npairs = h_mem.shape[2]
                for pr in range(npairs):
                    mb = block(mem, c * npairs + pr, NM)
                    for h in range(2):
                        for a in range(2):
                            for j in range(_L):
                                h_mem[k, h, pr, a, lo + j] = mb[(2 * h + a) * _L + j]
                h_mo[k, :, :, :, lo:lo + _L] = out_mo[c]
                h_sp[k, :, :, :, lo:lo + _L] = out_sp[c]
                h_vis[k, :, :, lo:lo + _L] = vis[c]
        tables(c, n, part, out_mo, out_sp, vis)
