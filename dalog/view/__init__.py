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

from dalog.view._blueprint import blueprint as blueprint
from dalog.view._live import LiveView as LiveView
from dalog.view._recording import APPLICATION_ID as APPLICATION_ID
from dalog.view._recording import Message as Message
from dalog.view._recording import log_session as log_session
from dalog.view._recording import new_recording as new_recording
from dalog.view._recording import recording_name as recording_name
from dalog.view._serve import DEFAULT_BIND as DEFAULT_BIND
from dalog.view._serve import check_port as check_port
from dalog.view._serve import has_display as has_display
from dalog.view._serve import start_server as start_server
from dalog.view._serve import start_viewer as start_viewer
from dalog.view.files import FileMessages as FileMessages
from dalog.view.files import SessionInput as SessionInput
from dalog.view.files import compare_role as compare_role
from dalog.view.files import layout_of as layout_of
from dalog.view.files import read_session as read_session
from dalog.view.files import save as save
from dalog.view.files import save_each as save_each
from dalog.view.files import stream_into as stream_into
from dalog.view.files import targets_in as targets_in
from dalog.view.files import write_rrd as write_rrd
from dalog.view.layout import Layout as Layout
from dalog.view.sinks import TIMELINE_TIME as TIMELINE_TIME
from dalog.view.sinks import TIMELINE_TURN as TIMELINE_TURN
from dalog.view.style import TextMode as TextMode
from dalog.view.style import color_of as color_of
from dalog.view.style import safe_text as safe_text
from dalog.view.style import utterance_text as utterance_text

__all__ = [
    # The blueprint (blueprint)
    "blueprint",
    # Recordings on disk into rerun (files)
    "FileMessages",
    "SessionInput",
    "compare_role",
    "layout_of",
    "read_session",
    "save",
    "save_each",
    "stream_into",
    "targets_in",
    "write_rrd",
    # What the blueprint needs to know of a session (layout)
    "Layout",
    # The live stream (live)
    "LiveView",
    # Rerun recordings of dalog sessions (recording)
    "APPLICATION_ID",
    "Message",
    "log_session",
    "new_recording",
    "recording_name",
    # servers and viewers, bound to 127.0.0.1 (serve)
    "DEFAULT_BIND",
    "has_display",
    "start_server",
    "check_port",
    "start_viewer",
    # where a Fold writes (sinks)
    "TIMELINE_TIME",
    "TIMELINE_TURN",
    # Colours, names and text of the rerun view (style)
    "TextMode",
    "color_of",
    "safe_text",
    "utterance_text",
]
