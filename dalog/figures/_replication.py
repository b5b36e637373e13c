"""How close the model comes to the paper: Table II's value against the simulation.

Input: one row per (participant, cell) with the paper's value and the simulated median
and 5-95 % interval over seeds (``dalog replicate``'s output; columns
:data:`dalog.figures.data.REPLICATION_SCHEMA`). One panel per cell, participants along
the x axis: the paper's value as a black diamond, the simulated median as a dot with its
interval as a bar, blue when the interval is at most 0.5 wide and grey when it is wider (a
wide interval holds almost any value, so its "hit" says little). A panel's title counts
the participants whose paper value lies in the interval and how many of those hits are
sharp (an interval narrower than 0.3); with the proper-score columns ``crps`` and
``null_crps`` (``dalog replicate --table``) it also gives the column's CRPS skill against
the mismatched-participant null, and the caption the overall skill.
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

SHARP = 0.3  # as dalog.replication.scores (the figures do not import the replication)
WIDE = 0.5
WIDE_COLOR = "#9a9a9a"


def replication(table: pl.DataFrame, *, source: str = "", note: str = "",
                columns: int = 3) -> Figure:
    """The replication figure of ``table`` (checked by :func:`data.replication_frame`);
    ``source`` (where the table came from) and ``note`` (e.g. the learner, parameters and
    seeds of the simulation) go into the caption."""
    t = data.replication_frame(table)
    scored = all(c in table.columns for c in ("crps", "null_crps"))
    if scored:
        t = t.with_columns(table["crps"].cast(pl.Float64), table["null_crps"].cast(
            pl.Float64))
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
        sharp = inside.filter(pl.col("hi") - pl.col("lo") < SHARP).height
        wide = inside.filter(pl.col("hi") - pl.col("lo") > WIDE).height
        what = (f"replication of Table II: paper vs simulated median and 5-95 % interval; "
                f"{inside.height} of {t.height} cells inside the interval ({sharp} sharp: "
                f"narrower than {SHARP:g}; {wide} wide: wider than {WIDE:g}, in grey)")
        if scored:
            what += f"; CRPS skill against the mismatched-participant null {_skill(t):.3f}"
        add_caption(fig, " · ".join(p for p in (what, source and f"table {source}",
                                                 f"{len(participants)} participants, "
                                                 f"{len(cells)} cells", note) if p),
                    width=DOUBLE)
    return fig


def _skill(rows: pl.DataFrame) -> float:
    null = rows["null_crps"].to_numpy().mean()
    return 1.0 - float(rows["crps"].to_numpy().mean()) / float(null) if null else float("nan")


def _panel(ax: Axes, rows: pl.DataFrame, cell: str, participants: list[str]) -> None:
    x = {p: i for i, p in enumerate(participants)}
    for wide, color, label in ((False, SIMULATED, "simulated: median, 5-95 % interval"),
                               (True, WIDE_COLOR, f"simulated, interval wider than {WIDE:g}")):
        part = rows.filter((pl.col("hi") - pl.col("lo") > WIDE) == wide)
        if part.height == 0:
            continue
        xs = [x[p] for p in part["participant"].to_list()]
        med = part["median"].to_list()
        err = [[m - lo for m, lo in zip(med, part["lo"].to_list(), strict=True)],
               [hi - m for m, hi in zip(med, part["hi"].to_list(), strict=True)]]
        ax.errorbar(xs, med, yerr=err, fmt="o", color=color, markersize=3.0,
                    elinewidth=0.9, capsize=1.5, label=label)
    ax.plot([x[p] for p in rows["participant"].to_list()], rows["paper"].to_list(),
            linestyle="none", marker="D", color=PAPER, markersize=3.0,
            label="paper (Table II)")
    k = rows.filter((pl.col("paper") >= pl.col("lo")) & (pl.col("paper") <= pl.col("hi")))
    sharp = k.filter(pl.col("hi") - pl.col("lo") < SHARP).height
    title = f"{cell} ({k.height}/{rows.height} inside, {sharp} sharp"
    if "crps" in rows.columns:
        title += f"; skill {_skill(rows):.2f}"
    ax.set_title(title + ")", loc="left")
    ax.set_ylim(-0.03, 1.03)
    fits = len(participants) * max(len(p) for p in participants) <= 24  # ~chars per panel
    ax.set_xticks(range(len(participants)), participants, rotation=0 if fits else 90)
    ax.set_xlim(-0.6, len(participants) - 0.4)
    ax.set_xlabel("participant")
