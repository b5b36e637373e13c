"""The camera at the selected turn, and the sound's level with the utterances' spans."""

from __future__ import annotations

import rerun.blueprint as rrb

from dalog.view.panels._common import legend
from dalog.view.sinks import TIMELINE_TIME


def camera_view() -> rrb.Spatial2DView:
    """The latest camera frame at the selected turn (or time)."""
    return rrb.Spatial2DView(name="camera", origin="/camera")


def sound_view() -> rrb.TimeSeriesView:
    """The sound's RMS level per block, and 1 inside each utterance's span, by time."""
    return rrb.TimeSeriesView(
        name="sound: level (RMS) and utterance spans, by time", origin="/audio",
        contents=["/audio/level", "/audio/speech"], plot_legend=legend("LeftTop"),
        time_ranges=[rrb.VisibleTimeRange(TIMELINE_TIME,
                                          start=rrb.TimeRangeBoundary.infinite(),
                                          end=rrb.TimeRangeBoundary.infinite())])


def media_tab() -> rrb.Vertical:
    """The camera above the sound."""
    return rrb.Vertical(camera_view(), sound_view(), row_shares=[2.0, 1.0],
                        name="camera & sound")
