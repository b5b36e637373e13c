"""A stepwise motion/speech table over P parameter sets, with per-set splits."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from dalog.learners.batch.numeric import softmax

F64 = npt.NDArray[np.float64]
Bool = npt.NDArray[np.bool_]


class SplitTable:
    """A stepwise motion/speech table for P sets: rows = particles, then their children."""

    def __init__(self, n: int, actions: int, q0: F64, tau: F64) -> None:
        size = q0.shape[0]
        self.n = n
        self.q = np.empty((3 * n, actions, size))
        self.q[:] = q0
        self.p = np.empty_like(self.q)
        self.p[:] = softmax(np.broadcast_to(q0, (actions, size)).copy(), tau)
        self.p_zero = softmax(np.zeros((actions, size)), tau)
        self.split = np.zeros((n, size), dtype=np.bool_)
        self.n_split = [0] * n
        self.size = size

    def mode(self, i: int) -> int:
        """0: particle ``i`` unsplit in every set; 2: split in every set; 1: mixed."""
        k = self.n_split[i]
        return 0 if k == 0 else 2 if k == self.size else 1

    def rows(self, i: int, belief: int) -> tuple[int, int]:
        return i, self.n + 2 * i + belief

    def get(self, t: F64, i: int, c: int, mode: int) -> F64:
        row: F64 = t[c] if mode == 2 else t[i]
        if mode == 1:
            row = np.where(self.split[i], t[c], t[i])
        return row

    def put(self, i: int, c: int, mode: int, q: F64, p: F64) -> None:
        if mode == 0:
            self.q[i] = q
            self.p[i] = p
        elif mode == 2:
            self.q[c] = q
            self.p[c] = p
        else:
            s = self.split[i]
            np.copyto(self.q[i], q, where=~s)
            np.copyto(self.p[i], p, where=~s)
            np.copyto(self.q[c], q, where=s)
            np.copyto(self.p[c], p, where=s)

    def do_split(self, i: int, det: Bool, q: F64, p: F64, zero: Bool) -> None:
        if zero.any():
            q = np.where(zero, 0.0, q)
            p = np.where(zero, self.p_zero, p)
        for c in (self.n + 2 * i, self.n + 2 * i + 1):
            np.copyto(self.q[c], q, where=det)
            np.copyto(self.p[c], p, where=det)
        self.split[i] |= det
        self.n_split[i] = int(self.split[i].sum())

    def visible(self) -> Bool:
        """(3n, P): the rows a QSnapshot shows (every particle, the split ones' children)."""
        v = np.zeros((3 * self.n, self.size), dtype=np.bool_)
        v[: self.n] = True
        v[self.n::2] = self.split
        v[self.n + 1::2] = self.split
        return v

