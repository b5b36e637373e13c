"""Fig. 3: the Yes−No walk of a particle's utterances, and the fixed process beside it.

rerun plots have one y axis, so the paper's right axis (P(recall) for the switching
learner, green) is its own plot beside the walk, on the same turn axis.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from dalog.view.layout import Layout
from dalog.view.panels._common import legend, plot, prob_axis


def walk_view(particle: str, lay: Layout) -> rrb.TimeSeriesView:
    """Cumulative Yes−No count of the utterances with ``particle``: one dot per
    utterance, blue circle rewarded +1, red triangle −1, from a grey start at (0, 0)."""
    return rrb.TimeSeriesView(
        name=f"{particle}: Yes\u2212No count by turn",
        origin="/",
        contents=plot([f"/utterances/{particle}/start", f"/utterances/{particle}/positive",
                       f"/utterances/{particle}/negative"], lay.compare),
        plot_legend=legend("LeftTop"))


def fixed_view(particle: str, lay: Layout) -> rrb.TimeSeriesView:
    """P(fixed action | the particle's states) by turn (Fig. 3's green line)."""
    action = lay.fixed[1] if lay.fixed else "?"
    return rrb.TimeSeriesView(
        name=f"{particle}: P({action}) by turn",
        origin="/",
        contents=plot([f"/utterances/{particle}/fixed/**"], lay.compare),
        axis_y=prob_axis(),
        plot_legend=legend("LeftBottom"))
