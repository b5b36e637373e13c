"""How close the model comes to the paper: Table II's value against the simulation.

Input: one row per (participant, cell) with the paper's value and the simulated median
and 5-95 % interval over seeds (``dalog replicate``'s output; columns
:data:`dalog.figures.data.REPLICATION_SCHEMA`). One panel per cell, participants along
the x axis: the paper's value as a black diamond, the simulated median as a blue dot with
its interval as a bar. A panel's title counts the participants whose paper value lies in
the interval.
"""

from __future__ import annotations

import math

import polars as pl
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from dalog.figures import data
from dalog.figures._style import (
    DOUBLE,
    PAPER,
    SIMULATED,
    add_caption,
    figure_legend,
    new_figure,
    style,
)


def replication(table: pl.DataFrame, *, source: str = "", note: str = "",
                columns: int = 3) -> Figure:
    """The replication figure of ``table`` (checked by :func:`data.replication_frame`);
    ``source`` (where the table came from) and ``note`` (e.g. the learner, parameters and
    seeds of the simulation) go into the caption."""
    t = data.replication_frame(table)
    cells = t["cell"].unique(maintain_order=True).to_list()
    participants = t["participant"].unique(maintain_order=True).to_list()
    ncols = min(columns, len(cells))
    nrows = math.ceil(len(cells) / ncols)
    inside = t.filter((pl.col("paper") >= pl.col("lo")) & (pl.col("paper") <= pl.col("hi")))
    with style():
        fig = new_figure(DOUBLE, 0.7 + 1.6 * nrows)
        axes = fig.subplots(nrows, ncols, squeeze=False, sharey=True)
        for k, cell in enumerate(cells):
            ax = axes[k // ncols, k % ncols]
            _panel(ax, t.filter(pl.col("cell") == cell), cell, participants)
            if k % ncols == 0:
                ax.set_ylabel("selection probability")
            if k + ncols < len(cells):
                ax.set_xlabel("")
        for k in range(len(cells), nrows * ncols):
            axes[k // ncols, k % ncols].set_visible(False)
        figure_legend(fig)
        what = (f"replication of Table II: paper vs simulated median and 5-95 % interval; "
                f"{inside.height} of {t.height} cells inside the interval")
        add_caption(fig, " · ".join(p for p in (what, source and f"table {source}",
                                                 f"{len(participants)} participants, "
                                                 f"{len(cells)} cells", note) if p),
                    width=DOUBLE)
    return fig


def _panel(ax: Axes, rows: pl.DataFrame, cell: str, participants: list[str]) -> None:
    x = {p: i for i, p in enumerate(participants)}
    xs = [x[p] for p in rows["participant"].to_list()]
    med = rows["median"].to_list()
    err = [[m - lo for m, lo in zip(med, rows["lo"].to_list(), strict=True)],
           [hi - m for m, hi in zip(med, rows["hi"].to_list(), strict=True)]]
    ax.errorbar(xs, med, yerr=err, fmt="o", color=SIMULATED, markersize=3.0,
                elinewidth=0.9, capsize=1.5, label="simulated: median, 5-95 % interval")
    ax.plot(xs, rows["paper"].to_list(), linestyle="none", marker="D", color=PAPER,
            markersize=3.0, label="paper (Table II)")
    k = rows.filter((pl.col("paper") >= pl.col("lo")) & (pl.col("paper") <= pl.col("hi")))
    ax.set_title(f"{cell} ({k.height}/{rows.height} inside)", loc="left")
    ax.set_ylim(-0.03, 1.03)
    fits = len(participants) * max(len(p) for p in participants) <= 24  # ~chars per panel
    ax.set_xticks(range(len(participants)), participants, rotation=0 if fits else 90)
    ax.set_xlim(-0.6, len(participants) - 0.4)
    ax.set_xlabel("participant")
