"""The blueprint: which views, in which tabs (declarative, one function per tab).

Tabs:

* **dashboard**: one column per particle (Fig. 3's walk beside the fixed process, then
  P(action) of the dashboard block: process for switching, motion for stepwise); below
  them the turn log, the memory and the session.
* **Figs. 8-10 · <block>**, one per block: one plot per particle (row) and action
  (column) in the paper's colours.
* **P(action)**: every block's P(action) per particle, with legends.
* **memory & Q**: the memory block and every block's Q values.
* **compare** (with ``--compare``): both sessions' turn logs and documents side by side.
* **camera & sound** (a session with media): the camera at the selected turn above the
  sound's level and the utterances' spans; the dashboard shows the camera too.

Rows are few enough that every plot keeps its y ticks at 1600 x 1000.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import rerun.blueprint as rrb

from dalog.view.layout import Layout, merged
from dalog.view.panels._common import COMPARE
from dalog.view.panels.media import camera_view, media_tab
from dalog.view.panels.memory import memory_q_view, memory_view
from dalog.view.panels.probabilities import action_view, probability_view, q_view
from dalog.view.panels.text import log_view, session_view
from dalog.view.panels.walk import fixed_view, walk_view
from dalog.view.sinks import TIMELINE_TURN


def particle_column(particle: str, lay: Layout) -> rrb.Vertical:
    """One particle: Fig. 3 beside the fixed process, then the dashboard block's plot."""
    rows: list[Any] = [rrb.Horizontal(walk_view(particle, lay), fixed_view(particle, lay),
                                      column_shares=[1.2, 1.0])]
    if lay.internal is not None:
        rows.append(probability_view(lay.internal, particle, lay))
    return rrb.Vertical(*rows, name=particle)


def dashboard(lay: Layout) -> rrb.Vertical:
    """The particles side by side; the turn log, memory and session below."""
    bottom: list[Any] = [log_view()]
    shares: list[float] = [4.0]
    if lay.memory:
        bottom.append(memory_view(lay))
        shares.append(2.2)
    bottom.append(session_view())
    shares.append(1.3)
    if lay.media:
        bottom.append(camera_view())
        shares.append(1.6)
    return rrb.Vertical(
        rrb.Horizontal(*(particle_column(p, lay) for p in lay.particles)),
        rrb.Horizontal(*bottom, column_shares=shares),
        row_shares=[2.6, 1.2], name="dashboard")


def figures(block: str, lay: Layout) -> rrb.Grid:
    """Figs. 8-10 of ``block``: a row per particle, a column per action; the colours are
    the same in every plot, so only the first has the legend (bottom left)."""
    actions = lay.actions.get(block, [])
    cells = [(p, a) for p in lay.particles for a in actions]
    return rrb.Grid(*(action_view(block, p, a, lay, corner="LeftBottom" if i == 0 else None)
                      for i, (p, a) in enumerate(cells)),
                    grid_columns=max(1, len(actions)), name=f"Figs. 8-10 · {block}")


def all_blocks(lay: Layout) -> rrb.Grid:
    """P(action) of every block and particle."""
    return rrb.Grid(*(probability_view(b, p, lay) for b in lay.blocks for p in lay.particles),
                    grid_columns=len(lay.particles), name="P(action)")


def memory_and_q(lay: Layout) -> rrb.Vertical:
    """The memory block (P and Q) above the Q values per block and particle."""
    q = rrb.Grid(*(q_view(b, p, lay) for b in lay.blocks for p in lay.particles),
                 grid_columns=len(lay.particles))
    if not lay.memory:
        return rrb.Vertical(q, name="memory & Q")
    return rrb.Vertical(rrb.Horizontal(memory_view(lay), memory_q_view(lay)), q,
                        row_shares=[1.0, float(max(1, len(lay.blocks)))], name="memory & Q")


def compare(lay: Layout) -> rrb.Vertical:
    """Both sessions' turn logs and documents side by side."""
    role = lay.compare or "compare"
    return rrb.Vertical(
        rrb.Horizontal(log_view(), log_view(f"{COMPARE}/log", what=f"{role} turns")),
        rrb.Horizontal(session_view(), session_view(f"{COMPARE}/session", what=role)),
        row_shares=[2.0, 1.0], name=f"compare ({role})")


def blueprint(layouts: Sequence[Layout], *, active_tab: int = 0) -> rrb.Blueprint:
    """The tabs of the sessions' merged layout (``active_tab``: the one shown first)."""
    lay = merged(layouts)
    tabs: list[Any] = [dashboard(lay), *(figures(b, lay) for b in lay.blocks),
                       all_blocks(lay), memory_and_q(lay)]
    if lay.compare:
        tabs.append(compare(lay))
    if lay.media:
        tabs.append(media_tab())
    return rrb.Blueprint(
        rrb.Tabs(*tabs, active_tab=active_tab),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE_TURN, play_state="following"),
    )
