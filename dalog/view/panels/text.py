"""The turn log and the session document."""

from __future__ import annotations

import rerun.blueprint as rrb
from rerun.blueprint.components import TimelineColumn

from dalog.view.sinks import TIMELINE_TIME, TIMELINE_TURN


def log_view(origin: str = "/log", what: str = "turns") -> rrb.TextLogView:
    """Every turn, correction, split and policy change. The lines carry the full turn
    number (``#123``); the view's own turn column, which truncates it, is hidden."""
    return rrb.TextLogView(
        name=f"{what}: INFO turn · WARN correction · SPLIT · POLICY change",
        origin=origin,
        columns=rrb.TextLogColumns(
            timeline_columns=[TimelineColumn(TIMELINE_TURN, visible=False),
                              TimelineColumn(TIMELINE_TIME, visible=False)],
            text_log_columns=["LogLevel", "Body"]))


def session_view(origin: str = "/session", what: str = "session") -> rrb.TextDocumentView:
    """Participant, learner, parameters, seed, teacher, world, summary."""
    return rrb.TextDocumentView(name=what, origin=origin)
