"""Re-reduction as pure functions of event streams: fold, check, compare.

Holds: :mod:`.fold` (a stream's derived events derived again by its learner, teacher-forced,
and what diverged; re-exported here, so ``dalog.reduce.derive`` is the public path),
:mod:`.check` (what a recording means, checked on every read: the turn protocol over a
stream), :mod:`.compare` (two streams side by side: first divergence, splits, final
probabilities). No I/O, no clock.

May import: :mod:`dalog.learners`, :mod:`dalog.world`, :mod:`dalog.events`,
:mod:`dalog.analysis` and the bottom (:mod:`dalog.run`, :mod:`dalog.errors`). Below
:mod:`dalog.mcap`, whose reader runs :mod:`.check` on every event it yields.
"""

from __future__ import annotations

from dalog.reduce.fold import Divergence as Divergence
from dalog.reduce.fold import DivergenceReport as DivergenceReport
from dalog.reduce.fold import Group as Group
from dalog.reduce.fold import Tally as Tally
from dalog.reduce.fold import derive as derive
from dalog.reduce.fold import derive_groups as derive_groups
from dalog.reduce.fold import derive_with_report as derive_with_report
from dalog.reduce.fold import fold as fold

__all__ = [
    # re-reduction
    "Divergence",
    "DivergenceReport",
    "Group",
    "Tally",
    "derive",
    "derive_groups",
    "derive_with_report",
    "fold",
]
