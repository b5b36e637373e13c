"""Figs. 8-10: the selection probability of each action of one block for one particle.

One panel per action ((a) nod, (b) head shake, ...); in each, the particle's state before
its split (blue circles), and after the split its Yes-utterance state (brown diamonds) and
No-utterance state (green crosses), the paper's markers; a dotted line at the split turn.
The x axis counts utterances (turns), the y axis is the probability after each rewarded
turn's update.

A session longer than :data:`dalog.figures.data.EXACT_TURNS` turns is drawn binned: per
bin of turns each curve keeps its first, lowest, highest and last point
(:func:`dalog.figures.data.thin`); shorter ones point by point.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

import polars as pl
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from dalog.errors import DalogError
from dalog.figures import data
from dalog.figures._style import (
    DOUBLE,
    SINGLE,
    VARIANT_STYLE,
    add_caption,
    as_int,
    caption,
    figure_legend,
    new_figure,
    style,
)

#: The actions the paper draws per block (others: every action of the block).
PAPER_ACTIONS: Final = {"motion": ("nod", "shake")}
ACTION_NAMES: Final = {"nod": "a nod", "shake": "a head shake", "none": "no motion",
                       "nee": "saying nee", "memorize": "memorization",
                       "recall": "recall & comparison"}
HEIGHT = 2.3


def fig_curves(tables: data.Tables, *, file: str | None = None, block: str | None = None,
               particle: str | None = None, actions: Sequence[str] | None = None
               ) -> Figure:
    """Figs. 8-10 of one session: ``block`` (the learner's default) for ``particle``
    (``ka`` when the world has it), one panel per action (the paper's, else all)."""
    info = data.one_session(tables, file)
    f = str(info["file"])
    learner = str(info["learner"])
    block = block or data.CURVE_BLOCK.get(learner)
    if block is None:
        raise DalogError(f"learner '{learner}' has no default block: give --block")
    particles = data.world_particles(tables)
    particle = particle or ("ka" if "ka" in particles else particles[0])
    if particle not in particles:
        raise DalogError(f"--particle {particle}: not a particle of {f} "
                              f"({', '.join(particles)})")
    known = data.block_actions(tables, block)
    if not known:
        raise DalogError(f"{f}: no snapshots of block '{block}'")
    chosen = list(actions) if actions else [
        a for a in PAPER_ACTIONS.get(block, known) if a in known] or known
    unknown = [a for a in chosen if a not in known]
    if unknown:
        raise DalogError(f"--action {', '.join(unknown)}: not an action of block "
                              f"'{block}' ({', '.join(known)})")
    curves = data.state_curves(tables, block=block, particle=particle, file=f,
                               width=data.bin_width(as_int(info.get("turns"))))
    splits = data.split_turns(tables, block=block).filter(
        (pl.col("file") == f) & (pl.col("state") == particle))
    split = int(splits["turn"][0]) if splits.height else None
    return draw(curves, chosen, info, block=block, particle=particle, split=split)


def draw(curves: pl.DataFrame, actions: Sequence[str], info: dict[str, object], *,
         block: str, particle: str, split: int | None) -> Figure:
    """The figure of :func:`fig_curves` from its data (one session's state curves)."""
    width = SINGLE if len(actions) == 1 else DOUBLE
    with style():
        fig = new_figure(width, HEIGHT)
        axes = fig.subplots(1, len(actions), squeeze=False, sharey=True)[0]
        turns = as_int(info.get("turns"))
        for i, (ax, action) in enumerate(zip(axes, actions, strict=True)):
            _panel(ax, curves.filter(pl.col("action") == action), action,
                   particle=particle, split=split, turns=turns,
                   letter=chr(ord("a") + i) if len(actions) > 1 else "")
            if i == 0:
                ax.set_ylabel("selection probability")
        figure_legend(fig)
        where = f"; {particle} split at turn {split}" if split is not None else "; no split"
        add_caption(fig, caption(info, what=f"Figs. 8-10: P(action | {particle}) of the "
                                 f"{block} block{where}", extra=data.binned_text(
                                     data.bin_width(turns))), width=width)
    return fig


def _panel(ax: Axes, curves: pl.DataFrame, action: str, *, particle: str,
           split: int | None, turns: int, letter: str) -> None:
    for variant in data.VARIANTS:
        s = curves.filter(pl.col("variant") == variant)
        if not s.height:
            continue
        st = VARIANT_STYLE[variant]
        label = str(st["label"]) if split is not None else f"{particle} (no split)"
        ax.plot(s["turn"].to_list(), s["p"].to_list(), color=st["color"],
                marker=st["marker"], linewidth=0.6,
                markersize=3.2 if st["marker"] == "x" else 2.6,
                markeredgewidth=0.7 if st["marker"] == "x" else 0.3, label=label)
    if split is not None:
        ax.axvline(split, color="#777777", linestyle=":", linewidth=0.8,
                   label="state split")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlim(0, max(turns, 1) + 1)
    ax.set_xlabel("utterances (turn)")
    name = ACTION_NAMES.get(action, action)
    ax.set_title(f"({letter}) {name}" if letter else name, loc="left")
