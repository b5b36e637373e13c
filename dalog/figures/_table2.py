"""Table II as a heat map across sessions: one row per session, one column per cell.

For the switching learner the columns are the paper's six cells (memorize and no speech
for yo, recall and nee for ne, recall and no speech for ka); for the stepwise learner,
the probability of the correct response of every state the sessions have (see
:func:`dalog.figures.data.table2_cells`). One panel per learner; every cell is written
with three decimals as in the paper; a cell a session does not have is grey and "–".
"""

from __future__ import annotations

import numpy as np
import polars as pl
from matplotlib.axes import Axes
from matplotlib.colors import Colormap
from matplotlib.figure import Figure
from matplotlib.image import AxesImage

from dalog.errors import DalogError
from dalog.figures import data
from dalog.figures._style import DOUBLE, SINGLE, add_caption, many_caption, new_figure, style

CMAP = "cividis"
LEARNER_ORDER = ("switching", "stepwise")  # the paper's Table II first


def table2(tables: data.Tables, *, at_turn: int | None = None) -> Figure:
    """Table II of every session in ``tables`` (at the end, or after ``at_turn``)."""
    cells = data.table2_cells(tables, at_turn=at_turn)
    if cells.height == 0:
        raise DalogError("no session has Q snapshots: nothing to draw in Table II")
    return draw(cells, data.session_info(tables), at_turn=at_turn)


def draw(cells: pl.DataFrame, info: pl.DataFrame, *, at_turn: int | None = None) -> Figure:
    """The figure of :func:`table2` from its long cells and the sessions' info."""
    present = cells["learner"].unique(maintain_order=True).to_list()
    learners = [lrn for lrn in LEARNER_ORDER if lrn in present]
    learners += sorted(set(present) - set(learners))
    shapes = []
    for lrn in learners:
        sub = cells.filter(pl.col("learner") == lrn)
        shapes.append((sub["file"].n_unique(), sub["cell"].n_unique()))
    cols = max(c for _, c in shapes)
    width = min(DOUBLE, max(SINGLE, 1.5 + 0.5 * cols))
    height = 0.75 + sum(0.55 + 0.17 * r for r, _ in shapes)
    with style():
        fig = new_figure(width, height)
        axes = fig.subplots(len(learners), 1, squeeze=False,
                            height_ratios=[r + 2 for r, _ in shapes])[:, 0]
        image = None
        for ax, lrn in zip(axes, learners, strict=True):
            image = _panel(ax, cells.filter(pl.col("learner") == lrn), lrn)
        if image is not None:
            bar = fig.colorbar(image, ax=list(axes), shrink=0.9, pad=0.02, aspect=30)
            bar.set_label("selection probability")
        when = "at the end" if at_turn is None else f"after turn {at_turn}"
        add_caption(fig, many_caption(info, what=f"Table II: selection probabilities "
                                      f"{when}", extra="U. = answered utterances"),
                    width=width)
    return fig


def _panel(ax: Axes, cells: pl.DataFrame, learner: str) -> AxesImage:
    rows = (cells.select("file", "participant", "turns").unique(maintain_order=True)
            .sort("participant", "file"))
    order = (cells.group_by("cell").agg(pl.col("order").min()).sort("order", "cell")
             ["cell"].to_list())
    grid = np.full((rows.height, len(order)), np.nan)
    row_of = {f: i for i, f in enumerate(rows["file"].to_list())}
    col_of = {c: j for j, c in enumerate(order)}
    for f, c, p in cells.select("file", "cell", "p").iter_rows():
        if p is not None:
            grid[row_of[f], col_of[c]] = p
    cmap: Colormap = _cmap()
    image = ax.imshow(grid, cmap=cmap, vmin=0.0, vmax=1.0, aspect="auto",
                      interpolation="nearest")
    for (i, j), v in np.ndenumerate(grid):
        if np.isnan(v):
            ax.text(j, i, "–", ha="center", va="center", fontsize=6, color="#555555")
        else:
            ax.text(j, i, f"{v:.3f}", ha="center", va="center", fontsize=5.5,
                    color="black" if v > 0.55 else "white")
    ax.set_xticks(range(len(order)), [c.replace(".", "\n", 1) for c in order])
    ax.xaxis.tick_top()
    ax.tick_params(axis="x", length=0, pad=2)
    labels = [f"{p} ({t} U.)" for p, t in rows.select("participant", "turns").iter_rows()]
    ax.set_yticks(range(rows.height), labels)
    ax.tick_params(axis="y", length=0)
    ax.grid(False)
    for side in ("top", "right", "bottom", "left"):
        ax.spines[side].set_visible(False)
    ax.set_title(f"{learner} learner: state / action", loc="left", pad=16)
    return image


def _cmap() -> Colormap:
    import matplotlib as mpl

    return mpl.colormaps[CMAP].with_extremes(bad="#dddddd")
