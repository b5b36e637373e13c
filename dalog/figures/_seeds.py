"""Learning curves across seeds: the median and a 5-95 % band per turn.

For many sessions of the same group (a simulated persona, else a participant) and
learner, the probability of the correct response to a Yes- and to a No-utterance with
each particle, by turn (:func:`dalog.figures.bands.learning_bands`; binned for a session
of more than 5,000 turns); one row of panels per
group, one panel per particle. At each turn the statistics are over the sessions that
reached it; the caption says how many there were at the first and the last turn, so a
thinning tail is visible for what it is.
"""

from __future__ import annotations

from collections.abc import Sequence

import polars as pl
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from dalog.errors import DalogError
from dalog.figures import bands, data
from dalog.figures._style import (
    DOUBLE,
    LABEL_COLOR,
    add_caption,
    figure_legend,
    many_caption,
    new_figure,
    style,
)

_LABEL = {"yes": "Yes-utterances", "no": "No-utterances"}


def learning_curves(tables: data.Tables, *, block: str | None = None,
                    particles: Sequence[str] | None = None, lo: float = 0.05,
                    hi: float = 0.95) -> Figure:
    """Median and [``lo``, ``hi``] band of P(correct response) per group and particle."""
    info = data.session_info(tables)
    learners = sorted(set(info["learner"].to_list()))
    if block is None:
        blocks = {data.CURVE_BLOCK.get(lrn) for lrn in learners}
        if len(blocks) != 1 or None in blocks:
            raise DalogError(f"learners {', '.join(learners)} have no common default "
                                  "block: give --block")
        block = str(blocks.pop())
    ps = list(particles) if particles else data.world_particles(tables)
    width = bands.bin_width(tables)
    lines = bands.learning_bands(tables, block=block, particles=ps, lo=lo, hi=hi,
                                 width=width)
    if lines.height == 0:
        raise DalogError(f"no snapshots of block '{block}' with a correct response "
                              f"for {', '.join(ps)}")
    return draw(lines, info, block=block, particles=ps, lo=lo, hi=hi, binned=width)


def draw(bands: pl.DataFrame, info: pl.DataFrame, *, block: str,
         particles: Sequence[str], lo: float = 0.05, hi: float = 0.95, binned: int = 1
         ) -> Figure:
    """The figure of :func:`learning_curves` from its bands (``binned``: the turns per
    bin they were binned by, said in the caption)."""
    groups = bands.select("group", "learner").unique(maintain_order=True).rows()
    width = DOUBLE
    with style():
        fig = new_figure(width, 0.6 + 1.8 * len(groups))
        rows = fig.subfigures(len(groups), 1, squeeze=False)[:, 0]
        axes_all = []
        for r, ((group, learner), row) in enumerate(zip(groups, rows, strict=True)):
            g = bands.filter((pl.col("group") == group) & (pl.col("learner") == learner))
            row.suptitle(f"{group} · {learner} learner", x=0.01, ha="left", fontsize=8.0)
            axes = row.subplots(1, len(particles), squeeze=False, sharey=True)[0]
            for c, (ax, p) in enumerate(zip(axes, particles, strict=True)):
                _panel(ax, g.filter(pl.col("particle") == p), lo=lo, hi=hi)
                ax.set_title(p, loc="left")
                if c == 0:
                    ax.set_ylabel("P(correct response)")
                if r == len(groups) - 1:
                    ax.set_xlabel("utterances (turn)")
                axes_all.append(ax)
        figure_legend(fig, axes=axes_all)
        counts = bands.group_by("group", "learner").agg(
            pl.col("n").first().alias("first"), pl.col("n").last().alias("last"))
        n_text = (f"sessions per group: {_span(counts['first'].to_list())} at the first "
                  f"turn, {_span(counts['last'].to_list())} at the last")
        add_caption(fig, many_caption(info, what=(
            f"learning curves of the {block} block: median and {_band(lo, hi)} band "
            "over sessions per turn"), extra=_joined(n_text, data.binned_text(binned, band=True))),
                    width=width)
    return fig


def _panel(ax: Axes, bands: pl.DataFrame, *, lo: float, hi: float) -> None:
    for label in ("yes", "no"):
        s = bands.filter(pl.col("label") == label)
        if not s.height:
            continue
        color = LABEL_COLOR[label]
        t = s["turn"].to_list()
        ax.fill_between(t, s["lo"].to_list(), s["hi"].to_list(), color=color, alpha=0.2,
                        linewidth=0, label=f"{_LABEL[label]}: {_band(lo, hi)} band")
        ax.plot(t, s["median"].to_list(), color=color, linewidth=1.1,
                label=f"{_LABEL[label]}: median")
    ax.set_ylim(-0.02, 1.02)


def _joined(*parts: str) -> str:
    return " · ".join(p for p in parts if p)


def _band(lo: float, hi: float) -> str:
    return f"{lo * 100:g}–{hi * 100:g} %"


def _span(values: Sequence[int]) -> str:
    lo, hi = min(values), max(values)
    return f"{lo}" if lo == hi else f"{lo}–{hi}"
