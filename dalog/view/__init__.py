"""Sessions on a rerun timeline: the only package of dalog that imports rerun.

One rerun recording per session (application id ``dalog``, recording name
``participant · file``), two timelines: ``turn`` (sequence) and ``time`` (the MCAP log
time). A whole file is folded once and sent in columns, a block of turns at a time, its
events streamed from the file, never held (:func:`log_session`, :class:`FileMessages`); a
session being recorded is streamed turn by turn with the same fold (:class:`LiveView`).
Several files become one .rrd each (:func:`save_each`): an .rrd holding several
recordings shows only one.

Entity paths (``{p}`` a particle, ``{s}`` a state key, ``{a}`` an action)::

    /probabilities/{block}/{s}/{a}   P(a | s) after each reward (Figs. 8-10); the
                                     memory block is under /memory instead
    /splits/{block}/{parent}         a marker at the split turn (y = the probability of
                                     the action that was punished)
    /utterances/{p}/positive         Fig. 3: the cumulative Yes-minus-No count at each
    /utterances/{p}/negative         utterance with {p} rewarded +1 (blue circles) / -1
                                     (red triangles)
    /utterances/{p}/fixed/{s}        Fig. 3's green line: P(fixed action | s) of a fixed
                                     block (switching: process.recall; stepwise:
                                     motion.nod), {s} the particle's states
    /memory/{object}_{word}          stepwise: P(consistent | pair)
    /memory/{object}/{word}          switching: P(word | object)
    /q/{block}/{s}/{a}               Q values of every block (memory included)
    /log                             one TextLog line per turn (INFO), corrections (WARN),
                                     splits (SPLIT), policy changes (POLICY)
    /session                         the session's properties as markdown
    /utterances/origin               an invisible point at (turn 0, 0) that makes every
                                     particle's plots start at turn 0, so columns line up
    /compare/...                     ``--compare``: the compared session (e.g. a replay)
                                     at the same paths, paler and thinner, its names
                                     suffixed with its role

Modules: :mod:`.style` (colours, text), :mod:`.layout`, :mod:`.fold` (events to
series), :mod:`.text` (log lines, session document), :mod:`.sinks` (columns, rows),
:mod:`.panels` (one module per panel family), :mod:`.blueprint` (the tabs),
:mod:`.recording`, :mod:`.files` (.rrd, servers), :mod:`.serve` (rerun child processes
bound to 127.0.0.1), :mod:`.live` (the live stream), :mod:`.screenshot`.
"""

from __future__ import annotations

from dalog.view.blueprint import blueprint
from dalog.view.files import (
    FileMessages,
    SessionInput,
    compare_role,
    layout_of,
    read_session,
    save,
    save_each,
    stream_into,
    targets_in,
    write_rrd,
)
from dalog.view.layout import Layout
from dalog.view.live import LiveView
from dalog.view.recording import (
    APPLICATION_ID,
    Message,
    log_session,
    new_recording,
    recording_name,
)
from dalog.view.serve import DEFAULT_BIND, has_display, start_server, start_viewer
from dalog.view.sinks import TIMELINE_TIME, TIMELINE_TURN
from dalog.view.style import TextMode, color_of, safe_text, utterance_text

__all__ = [
    "APPLICATION_ID",
    "DEFAULT_BIND",
    "TIMELINE_TIME",
    "TIMELINE_TURN",
    "FileMessages",
    "Layout",
    "LiveView",
    "Message",
    "SessionInput",
    "TextMode",
    "blueprint",
    "color_of",
    "compare_role",
    "has_display",
    "layout_of",
    "log_session",
    "new_recording",
    "read_session",
    "recording_name",
    "safe_text",
    "save",
    "save_each",
    "start_server",
    "start_viewer",
    "stream_into",
    "targets_in",
    "utterance_text",
    "write_rrd",
]
