"""The memory block: what the robot knows of objects and words, and its Q values."""

from __future__ import annotations

import rerun.blueprint as rrb

from dalog.view.layout import Layout
from dalog.view.panels._common import Corner, legend, plot, prob_axis


def memory_what(lay: Layout) -> str:
    """The memory plot's quantity for the layout's learners."""
    if set(lay.learners) == {"stepwise"}:
        return "P(consistent | object ~ word)"
    if set(lay.learners) == {"switching"}:
        return "P(word | object)"
    return "P(consistent | object ~ word) / P(word | object)"


def memory_view(lay: Layout) -> rrb.TimeSeriesView:
    """P(consistent | object, word) (stepwise) or P(word | object) (switching); one
    legend entry per line, thick lines for the world's true pairs."""
    return rrb.TimeSeriesView(
        name=f"memory: {memory_what(lay)} by turn", origin="/",
        contents=plot(["/memory/**"], lay.compare),
        axis_y=prob_axis(),
        plot_legend=legend(memory_corner(lay)))


def memory_corner(lay: Layout) -> Corner:
    """Where the memory plot is emptiest: stepwise values leave 0.5 upwards early and
    downwards late (bottom left is free); switching ones stay in the middle."""
    return "LeftBottom" if set(lay.learners) == {"stepwise"} else "RightBottom"


def memory_q_view(lay: Layout) -> rrb.TimeSeriesView:
    """Q values of the memory block (legend only for the switching learner's few)."""
    many = "stepwise" in lay.learners  # two series per pair: 12 entries
    return rrb.TimeSeriesView(
        name="memory: Q by turn" + (" (hover a line for its pair)" if many else ""),
        origin="/",
        contents=plot(["/q/memory/**"], lay.compare),
        plot_legend=legend(None if many else memory_corner(lay)))
