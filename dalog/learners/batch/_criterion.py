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

I64 = npt.NDArray[np.int64]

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


def criterion_table(learner: str, block: str, particles: tuple[str, ...],
                    keys: Sequence[str], actions: Sequence[str], splits: bool) -> I64:
    """Per particle ``i`` of ``block``: (defined, required, correct action of the
    particle's state, of its ``_yes`` child, of its ``_no`` child), shape (n, 5); an
    action is -1 where the block has no correct response for the state. ``keys``: the
    block's state keys (particles, then ``_yes``/``_no`` of each where ``splits``)."""
    n = len(particles)
    correct = _correct_table(learner, block, keys, actions)
    out = np.full((n, 5), -1, dtype=np.int64)
    for i, particle in enumerate(particles):
        required = (learner, block, particle) in SPLIT_REQUIRED
        ok = required or correct[i] >= 0
        if splits:
            ok = ok and correct[n + 2 * i] >= 0 and correct[n + 2 * i + 1] >= 0
            out[i, 3:] = correct[n + 2 * i], correct[n + 2 * i + 1]
        out[i, :3] = int(ok), int(required), correct[i]
    return out
