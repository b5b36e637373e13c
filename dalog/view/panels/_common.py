"""What the panel modules share: the probability axis, legends, compared contents."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final, Literal

import rerun.blueprint as rrb

COMPARE: Final = "/compare"
PROB_AXIS: Final = (0.0, 1.0)


def plot(contents: Sequence[str], compare: str | None) -> list[str]:
    """A plot's contents: ``contents`` and their compared counterparts."""
    return [*with_compare(contents, compare)]


def prob_axis() -> rrb.ScalarAxis:
    """The y axis of every probability plot: 0..1, locked."""
    return rrb.ScalarAxis(range=PROB_AXIS, zoom_lock=True)


Corner = Literal["LeftTop", "RightTop", "LeftBottom", "RightBottom"]


def legend(corner: Corner | None) -> rrb.PlotLegend:
    """A legend in ``corner`` ("LeftTop", ...), or hidden when None."""
    if corner is None:
        return rrb.PlotLegend(visible=False)
    return rrb.PlotLegend(corner=corner, visible=True)


def with_compare(contents: Sequence[str], compare: str | None) -> list[str]:
    """``contents`` and, for a compared session, the same queries under /compare."""
    out = list(contents)
    if compare:
        out += [COMPARE + c for c in contents if not c.startswith(COMPARE)]
    return out
