"""The live stream: the dashboard of a session being recorded, updated on every event.

The same :class:`~dalog.view._fold.Fold` as for files, writing row by row; the blueprint
is sent again whenever the layout grows (a new block, action or split state).
"""

from __future__ import annotations

import time

import rerun as rr

from dalog import events as ev
from dalog.view._blueprint import blueprint
from dalog.view._fold import Fold
from dalog.view._recording import new_recording, recording_name, send_properties
from dalog.view._serve import DEFAULT_BIND, RerunProcess, start_server, url_of
from dalog.view.sinks import Immediate
from dalog.view.style import TextMode


class LiveView:
    """The dashboard of a session being recorded, updated on every event.

    >>> live = LiveView.serve(start)            # doctest: +SKIP
    >>> session.add_listener(live.on_event)     # doctest: +SKIP
    >>> print(live.open_command)                # doctest: +SKIP

    ``LiveView(rec)`` streams into any recording stream (a file, a viewer, a server).
    """

    def __init__(self, rec: rr.RecordingStream, *, file: str = "",
                 start: ev.SessionStart | None = None, start_time_ns: int | None = None,
                 mode: TextMode = TextMode.native) -> None:
        self.rec = rec
        self.file = file
        self.mode = mode
        self.url: str | None = None
        self.web_url: str | None = None
        self.server: RerunProcess | None = None
        self._fold = Fold(Immediate(rec, mode), file=file, mode=mode)
        self._sent: tuple[object, ...] | None = None
        self._started = False
        if start is not None:
            self.on_event(start, start_time_ns if start_time_ns is not None else 0)

    @classmethod
    def serve(cls, start: ev.SessionStart | None = None, *, file: str = "",
              grpc_port: int | None = None, web: bool = False, web_port: int | None = None,
              start_time_ns: int | None = None, bind: str = DEFAULT_BIND) -> LiveView:
        """Serve the live view (a rerun server bound to ``bind``; ``web``: also the web
        viewer); returns once the server listens."""
        server = start_server(bind=bind, grpc_port=grpc_port or 9876, web=web,
                              web_port=web_port or 9090)
        view = cls.connect(start, file=file, url=server.url, start_time_ns=start_time_ns)
        view.server = server
        view.url = server.url
        view.web_url = server.web_url
        return view

    @classmethod
    def connect(cls, start: ev.SessionStart | None = None, *, file: str = "",
                url: str | None = None, start_time_ns: int | None = None) -> LiveView:
        """Stream the live view into a viewer (or server) already running at ``url``."""
        rec = new_recording(recording_name(start, file))
        rec.connect_grpc(url or url_of(DEFAULT_BIND, 9876))
        view = cls(rec, file=file)
        if start is not None:
            view.on_event(start, start_time_ns if start_time_ns is not None
                          else time.time_ns())
        return view

    @property
    def open_command(self) -> str:
        """The shell command that opens a native viewer on this live view."""
        if self.web_url:
            return f"rerun {self.url}  (or open {self.web_url})"
        return f"rerun {self.url}" if self.url else "(not served)"

    def on_event(self, event: ev.Event, log_time_ns: int) -> None:
        """Show one event (in write order) with its log time."""
        if isinstance(event, ev.SessionStart):
            if self._started and self._fold.start == event:
                return  # the start given to the constructor, seen again from the listener
            self._started = True
            self.rec.send_recording_start_time_nanos(log_time_ns)
            self.rec.send_recording_name(recording_name(event, self.file, self.mode))
            send_properties(self.rec, event, self.file, self.mode)
        self._fold.feed(event, log_time_ns)
        self._maybe_send_blueprint()

    def _maybe_send_blueprint(self) -> None:
        lay = self._fold.layout
        key = lay.key()
        if key != self._sent and lay.particles:
            self._sent = key
            self.rec.send_blueprint(blueprint([lay]))

    def close(self) -> None:
        """Flush what is pending (a server keeps serving until :meth:`stop`)."""
        self._fold.finish()
        self.rec.flush()

    def stop(self) -> None:
        """Close, and stop the server this view started (if any)."""
        self.close()
        if self.server is not None:
            self.server.stop()
