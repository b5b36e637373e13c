"""Turns to criterion, computed along a batch run (keeping every turn's tables would not
fit): per block with correct responses (:data:`dalog.analysis.CORRECT_RESPONSES`) and per
particle, the condition at a rewarded turn is that every state of the particle in use
(the particle's state while unsplit, else both ``_yes`` and ``_no``) gives its correct
action a probability above the threshold; the particles in :data:`SPLIT_REQUIRED`
(stepwise motion ``ka``: a question needs ``ka_yes`` -> nod *and* ``ka_no`` -> shake)
meet it only once split. The criterion turn is the first rewarded turn from which the
condition holds at every later rewarded turn (as ``dalog.analysis.turns_to_criterion``),
-1 if never.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

import numpy as np
import numpy.typing as npt

from dalog.analysis import CORRECT_RESPONSES

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
Bool = npt.NDArray[np.bool_]

#: (learner, block, particle) whose criterion needs the particle's state split.
SPLIT_REQUIRED: Final[frozenset[tuple[str, str, str]]] = frozenset(
    {("stepwise", "motion", "ka")})


def _correct_table(learner: str, block: str, keys: Sequence[str],
                   actions: Sequence[str]) -> list[int]:
    table = CORRECT_RESPONSES.get(learner, {}).get(block, {})
    out = []
    for k in keys:
        a = table.get(k, table.get("*"))
        out.append(actions.index(a) if a is not None and a in actions else -1)
    return out


class Criterion:
    """Running turns-to-criterion of one block, per particle and parameter set."""

    def __init__(self, learner: str, block: str, particles: tuple[str, ...],
                 keys: Sequence[str], actions: Sequence[str], size: int,
                 threshold: float, splits: bool) -> None:
        n = len(particles)
        self.correct = _correct_table(learner, block, keys, actions)
        self.threshold = threshold
        self.n = n
        self.splits = splits
        self.required = [(learner, block, p) in SPLIT_REQUIRED for p in particles]
        defined = []
        for i in range(n):
            ok = self.required[i] or self.correct[i] >= 0
            if splits:
                ok = ok and self.correct[n + 2 * i] >= 0 and self.correct[n + 2 * i + 1] >= 0
            defined.append(ok)
        self.defined = np.array(defined, dtype=np.bool_)
        self.cond = np.zeros((n, size), dtype=np.bool_)
        self.since = np.full((n, size), -1, dtype=np.int64)

    def update(self, i: int, turn: int, p: F64, split: Bool | None, n_split: int) -> None:
        if not self.defined[i]:
            return
        th = self.threshold
        size = self.cond.shape[1]
        if self.required[i] or n_split == size:
            parent: Bool = np.zeros(size, dtype=np.bool_)
        else:
            parent = p[i, self.correct[i]] > th
        if split is None or n_split == 0:
            new = parent
        else:
            n = self.n
            kids = ((p[n + 2 * i, self.correct[n + 2 * i]] > th)
                    & (p[n + 2 * i + 1, self.correct[n + 2 * i + 1]] > th))
            new = kids if n_split == size else np.where(split, kids, parent)
        became = new & ~self.cond[i]
        if became.any():
            self.since[i][became] = turn
        self.cond[i] = new

    def result(self) -> I64:
        return np.asarray(np.where(self.cond, self.since, -1), dtype=np.int64)

