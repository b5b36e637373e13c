"""P(action | state) of the learner's blocks, per particle; Figs. 8-10; Q values.

* :func:`probability_view` (dashboard): one plot per block and particle, every action
  in its colour, the particle's split states in darker (Yes-utterances, circles) and
  lighter (No-utterances, crosses) shades, a white diamond at the split.
* :func:`action_view` (Figs. 8-10): one plot per block, particle and action, as the
  paper draws it: before the split in blue circles, the Yes-utterance state in brown
  diamonds, the No-utterance state in green crosses (blueprint overrides recolour the
  same series, so no data is logged twice).
"""

from __future__ import annotations

from typing import Any, cast

import rerun as rr
import rerun.blueprint as rrb

from dalog.view.layout import Layout
from dalog.view.panels._common import COMPARE, Corner, legend, plot, prob_axis
from dalog.view.style import PAPER_VARIANTS, compare_color, rgba

SUFFIXES = {"": "", "yes": "_yes", "no": "_no"}


def _states(root: str, block: str, particle: str) -> list[str]:
    return [f"{root}/{block}/{particle}{sfx}/**" for sfx in SUFFIXES.values()]


def probability_view(block: str, particle: str, lay: Layout, *,
                     corner: Corner | None = None) -> rrb.TimeSeriesView:
    """P(action | state) of ``block`` for ``particle`` and its split states.

    ``corner``: where the legend goes; by default it is shown (top left, where the
    curves have not yet left 1/n) while the particle's state has not split (one entry
    per action), else hidden (three per action) and the title gives the key.
    """
    if corner is None and not lay.has_split(block, particle):
        corner = "LeftTop"
    key = (" \u00b7 dark \u25cf Yes-U, pale \u00d7 No-U" if lay.has_split(block, particle)
           else "")
    return rrb.TimeSeriesView(
        name=f"{particle}: {block} P(action) by turn{key}",
        origin="/",
        contents=plot([*_states("/probabilities", block, particle),
                       f"/splits/{block}/{particle}"], lay.compare),
        axis_y=prob_axis(),
        plot_legend=legend(corner))


def _paper_style(variant: str, *, compared: str | None) -> list[Any]:
    color, marker, name = PAPER_VARIANTS[variant]
    width, size = 1.5, 2.5
    if compared:
        color, name, width, size = compare_color(color), f"{name} · {compared}", 0.8, 1.5
    c = rgba(color)
    return [rr.SeriesLines(colors=c, names=name, widths=width).visualizer(),
            rr.SeriesPoints(colors=c, names=name, markers=marker,
                            marker_sizes=size).visualizer()]


def action_view(block: str, particle: str, action: str, lay: Layout, *,
                corner: Corner | None = "LeftBottom") -> rrb.TimeSeriesView:
    """Figs. 8-10: P(``action``) for ``particle`` before its split, and for its
    Yes-/No-utterance states after it, in the paper's colours and markers."""
    paths = {v: f"/probabilities/{block}/{particle}{sfx}/{action}"
             for v, sfx in SUFFIXES.items()}
    overrides: dict[str, list[Any]] = {p: _paper_style(v, compared=None)
                                       for v, p in paths.items()}
    if lay.compare:
        overrides |= {COMPARE + p: _paper_style(v, compared=lay.compare)
                      for v, p in paths.items()}
    return rrb.TimeSeriesView(
        name=f"{particle}: {block} P({action}) by turn",
        origin="/",
        contents=list(overrides),
        axis_y=prob_axis(),
        plot_legend=legend(corner),
        overrides=cast(Any, overrides))


def q_view(block: str, particle: str, lay: Layout) -> rrb.TimeSeriesView:
    """Q values of ``block`` for ``particle`` and its split states."""
    return rrb.TimeSeriesView(
        name=f"{particle}: {block} Q by turn", origin="/",
        contents=plot(_states("/q", block, particle), lay.compare),
        axis_y=rrb.ScalarAxis(range=(-1.0, 1.0)),
        plot_legend=legend(None if lay.has_split(block, particle) else "LeftBottom"))
