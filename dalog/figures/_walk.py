"""Fig. 3: the Yes-minus-No walk of one session's utterances, per particle.

Left axis: the cumulative difference of Yes- and No-utterances with the particle, one dot
per utterance at its turn (+1 Yes, -1 No), a blue circle when it was rewarded +1 and a
red triangle when -1. Right axis: the selection probability of one *fixed* process for
that particle (the paper's green line: P(recall & comparison) for the switching learner;
:data:`dalog.figures.data.FIXED_PROCESS`), after each rewarded turn; after a split the
``_yes`` (dashed) and ``_no`` (dotted) children continue it.

A session longer than :data:`dalog.figures.data.EXACT_TURNS` turns is drawn binned: per
bin of turns each line and each reward's markers keep their first, lowest, highest and
last point (:func:`dalog.figures.data.thin`); shorter ones point by point.
"""

from __future__ import annotations

from collections.abc import Sequence

import polars as pl
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from dalog.errors import DalogError
from dalog.figures import data
from dalog.figures._style import (
    DOUBLE,
    NEGATIVE,
    POSITIVE,
    PROCESS,
    SINGLE,
    add_caption,
    as_int,
    caption,
    figure_legend,
    new_figure,
    style,
)

_LINESTYLE = {"": "-", "yes": "--", "no": ":"}
_VARIANT_LABEL = {"": "P({action}) (right axis)", "yes": "P({action}), Yes-state after split",
                  "no": "P({action}), No-state after split"}
HEIGHT = 2.4


def fig3(tables: data.Tables, *, file: str | None = None,
         particles: Sequence[str] | None = None, process: str | None = None) -> Figure:
    """Fig. 3 of one session (``file``: which, when the tables hold several)."""
    info = data.one_session(tables, file)
    block, action = data.fixed_process_of(str(info["learner"]), process)
    f = str(info["file"])
    width = data.bin_width(as_int(info.get("turns")))
    walk = data.walk(tables, file=f, width=width)
    fixed = data.fixed_process(tables, block=block, action=action, file=f, width=width)
    ps = list(particles) if particles else [
        p for p in data.world_particles(tables) if p in set(walk["particle"].to_list())]
    unknown = [p for p in ps if p not in set(data.world_particles(tables))]
    if unknown:
        raise DalogError(f"--particle {', '.join(unknown)}: not a particle of {f} "
                              f"({', '.join(data.world_particles(tables))})")
    if not ps:
        raise DalogError(f"{f}: no answered utterance to draw")
    return draw(walk, fixed, ps, info, block=block, action=action)


def draw(walk: pl.DataFrame, fixed: pl.DataFrame, particles: Sequence[str],
         info: dict[str, object], *, block: str, action: str) -> Figure:
    """The figure of :func:`fig3` from its data (one session's walk and fixed process)."""
    width = SINGLE if len(particles) == 1 else DOUBLE
    with style():
        fig = new_figure(width, HEIGHT)
        axes = fig.subplots(1, len(particles), squeeze=False)[0]
        turns = as_int(info.get("turns"))
        for i, (ax, p) in enumerate(zip(axes, particles, strict=True)):
            _panel(ax, walk.filter(pl.col("particle") == p),
                   fixed.filter(pl.col("particle") == p), p, action=action,
                   letter=chr(ord("a") + i) if len(particles) > 1 else "", turns=turns)
        figure_legend(fig)
        add_caption(fig, caption(info, what=f"Fig. 3: Yes−No walk and P({action}) of the "
                                 f"{block} block", extra=data.binned_text(
                                     data.bin_width(turns))), width=width)
    return fig


def _panel(ax: Axes, walk: pl.DataFrame, fixed: pl.DataFrame, particle: str, *,
           action: str, letter: str, turns: int) -> None:
    for value, color, marker, label in ((1, POSITIVE, "o", "reward +1"),
                                        (-1, NEGATIVE, "^", "reward −1")):
        pts = walk.filter(pl.col("reward") == value)
        ax.plot(pts["turn"].to_list(), pts["cum"].to_list(), linestyle="none",
                marker=marker, color=color, markersize=2.6 if marker == "o" else 3.0,
                label=label)
    ax.axhline(0, color="#888888", linewidth=0.5)
    ax.set_xlim(0, max(turns, as_int(walk["turn"].max()), 1) + 1)
    ax.set_xlabel("utterances (turn)")
    ax.set_ylabel(f"Yes − No utterances with {particle}")
    ax.set_title(f"({letter}) {particle}" if letter else particle, loc="left")
    right = ax.twinx()
    right.grid(False)
    right.spines["top"].set_visible(False)
    for variant in data.VARIANTS:
        s = fixed.filter(pl.col("variant") == variant)
        if s.height:
            right.plot(s["turn"].to_list(), s["p"].to_list(), color=PROCESS,
                       linestyle=_LINESTYLE[variant], linewidth=1.0,
                       label=_VARIANT_LABEL[variant].format(action=action))
    right.set_ylim(0.0, 1.02)
    right.set_ylabel(f"selection probability P({action})", color=PROCESS)
    right.tick_params(axis="y", colors=PROCESS)
