"""Numpy forms of the learners' numbers over P parameter sets (axis -1 = P).

Each function computes, for every parameter set at once, what its scalar namesake in
:mod:`dalog.learners.base` computes, in the scalar's order of operations (so results
agree to about one ulp: numpy's ``exp`` and libm's differ in the last bit now and then):

* :func:`learn`: eq. (1) on one action of a row, in place;
* :func:`softmax`: eq. (2) over axis 0 of ``(actions, P)``;
* :func:`sample`: the sampled action (first cumulative probability above the draw;
  rounding below the draw: the last non-zero action), :func:`diverges` whether it is not
  a given action, :func:`argmax` ties to the first.

Shared by the batch reducer's kernels and by batch simulations.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
Bool = npt.NDArray[np.bool_]


def learn(row: F64, a: int, r: float | F64, alpha: F64) -> None:
    """Eq. (1) on action ``a`` of ``row`` (actions, P), in place: ``q + alpha * (r - q)``."""
    row[a] = row[a] + alpha * (r - row[a])


def softmax(q: F64, tau: F64) -> F64:
    """Eq. (2) over axis 0 of ``q`` (actions, P), in the scalar learner's order."""
    m = np.maximum(q[0], q[1])
    for k in range(2, q.shape[0]):
        m = np.maximum(m, q[k])
    e: F64 = q - m
    e /= tau
    np.exp(e, out=e)
    s = e[0] + e[1]
    for k in range(2, e.shape[0]):
        s += e[k]
    e /= s
    return e


def _last_nonzero(p: F64) -> I64:
    return np.asarray(p.shape[0] - 1 - np.argmax(p[::-1] > 0.0, axis=0), dtype=np.int64)


def sample(p: F64, d: F64) -> I64:
    """The sampled action: the first whose cumulative probability exceeds the draw (the
    cumulative sums added left to right, as ``dalog.learners.base.sample``)."""
    cum = p[0]
    own = np.asarray(cum <= d, dtype=np.int64)
    for k in range(1, p.shape[0]):
        cum = cum + p[k]
        own += cum <= d
    over = own == p.shape[0]
    if over.any():  # rounding left the total below the draw: the last non-zero action
        own = np.where(over, _last_nonzero(p), own)
    return own


def diverges(p: F64, d: F64, a: int) -> Bool:
    """Whether the sampled action under ``p`` and draw ``d`` is not ``a`` (as
    :func:`sample`)."""
    lo = p[0] if a > 0 else None
    for k in range(1, a):
        assert lo is not None
        lo = lo + p[k]
    hi = p[0] if lo is None else lo + p[a]
    same = d < hi
    if lo is not None:
        same &= lo <= d
    total = hi
    for k in range(a + 1, p.shape[0]):
        total = total + p[k]
    over = d >= total
    if over.any():  # rounding left the total below the draw: the last non-zero action
        same = np.where(over, _last_nonzero(p) == a, same)
    return np.asarray(~same, dtype=np.bool_)


def argmax(p: F64) -> I64:
    """The largest action of each set (ties to the first), as ``base.argmax``."""
    return np.asarray(np.argmax(p, axis=0), dtype=np.int64)



def filled(rows: tuple[int, ...], actions: int, q0: F64, tau: F64) -> tuple[F64, F64]:
    """Q tables ``rows + (actions, P)`` at ``q0`` and their softmax (the learners' start)."""
    size = q0.shape[0]
    q = np.empty((*rows, actions, size))
    q[...] = q0
    p = np.empty_like(q)
    p[...] = softmax(np.broadcast_to(q0, (actions, size)).copy(), tau)
    return q, p
