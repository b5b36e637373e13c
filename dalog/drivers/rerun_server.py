"""A local rerun gRPC server for ``dalog record --serve``, bound where it is told.

rerun's in-process ``serve_grpc`` listens on every interface (0.0.0.0) and has no way to
say otherwise; the ``rerun`` binary that rerun-sdk ships takes ``--bind``. So the live
view runs a headless ``rerun --serve-grpc --bind ADDRESS --port PORT`` beside the
session, streams into it (:meth:`dalog.view.LiveView.connect`), and stops it when the
session ends. Decision: 127.0.0.1 unless ``--bind`` says otherwise (issue: local by
default); the server holds the session's data for viewers that connect later, as the
in-process one did, until the recording ends.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from typing import Final

from dalog.errors import DalogError

#: rerun's default gRPC port.
DEFAULT_PORT: Final = 9876


class RerunServer:
    """A headless rerun gRPC server process (``stop`` ends it)."""

    def __init__(self, *, bind: str = "127.0.0.1", port: int | None = None,
                 timeout_s: float = 20.0) -> None:
        self.bind = bind
        self.port = DEFAULT_PORT if port is None else port
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "rerun", "--serve-grpc", "--bind", bind, "--port",
             str(self.port)], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL)
        host = "127.0.0.1" if bind in ("0.0.0.0", "::") else bind
        deadline = time.monotonic() + timeout_s
        while True:
            if self._proc.poll() is not None:
                raise DalogError(f"cannot serve the rerun live view on {bind}:{self.port} "
                                 "(is the port in use?)")
            try:
                with socket.create_connection((host, self.port), timeout=0.5):
                    break
            except OSError:
                if time.monotonic() > deadline:
                    self.stop()
                    raise DalogError(f"the rerun live view on {bind}:{self.port} did not "
                                     f"start within {timeout_s:.0f} s") from None
                time.sleep(0.1)
        self.url = f"rerun+http://{host}:{self.port}/proxy"

    @property
    def open_command(self) -> str:
        """The shell command that opens a viewer on this server."""
        return f"rerun --connect {self.url}"

    def stop(self) -> None:
        """End the server (idempotent)."""
        if self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
