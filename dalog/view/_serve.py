"""Servers and viewers, run as ``rerun`` child processes that bind 127.0.0.1.

rerun's in-process gRPC server listens on every interface; a session recording of people
should not be reachable from the network unless asked for. So dalog starts the ``rerun``
command line itself: ``rerun --serve-grpc`` (or ``--serve-web`` for the web viewer, or
the native viewer) with ``--bind`` (default ``127.0.0.1``), waits until its port answers,
and logs into it with ``connect_grpc``. The child stops with :meth:`RerunProcess.stop`,
at interpreter exit, and when this process dies (``setpriv --pdeathsig``, Linux).
"""

from __future__ import annotations

import atexit
import contextlib
import os
import shutil
import socket
import subprocess
import time
from pathlib import Path
from urllib.parse import quote

from dalog.errors import DalogError

DEFAULT_BIND = "127.0.0.1"


def rerun_executable() -> str:
    """The rerun binary of the installed rerun-sdk (else ``rerun`` on PATH)."""
    try:
        import rerun_cli

        binary = Path(rerun_cli.__file__).with_name("rerun")
        if binary.is_file():
            return str(binary)
    except ImportError:  # pragma: no cover - rerun-sdk always ships it
        pass
    found = shutil.which("rerun")
    if found is None:
        raise DalogError("no rerun executable found (is rerun-sdk installed?)")
    return found


def _die_with_parent() -> list[str]:
    """A command prefix that sends the child SIGTERM when this process dies (util-linux
    ``setpriv --pdeathsig``; no ``preexec_fn``, which is unsafe with threads)."""
    found = shutil.which("setpriv")
    return [found, "--pdeathsig", "TERM", "--"] if found else []


def listening(host: str, port: int) -> bool:
    """Whether something accepts connections on ``host:port``."""
    with contextlib.suppress(OSError), socket.create_connection((host, port), timeout=0.5):
        return True
    return False


def _host(bind: str) -> str:
    """Where to connect to a server bound to ``bind``."""
    return "127.0.0.1" if bind in ("0.0.0.0", "::", "") else bind


def url_of(bind: str, port: int) -> str:
    return f"rerun+http://{_host(bind)}:{port}/proxy"


class RerunProcess:
    """A ``rerun`` child process (server or viewer) listening on ``bind:port``."""

    def __init__(self, args: list[str], *, bind: str, port: int, web_port: int | None = None,
                 detach: bool = False) -> None:
        env = {**os.environ, "CI": os.environ.get("CI", "1")} if not detach else None
        cmd = [*([] if detach else _die_with_parent()), rerun_executable(), *args,
               "--bind", bind, "--port", str(port)]
        self.bind, self.port, self.web_port = bind, port, web_port
        self.url = url_of(bind, port)
        self.proc = subprocess.Popen(
            cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL if detach else subprocess.PIPE, env=env,
            start_new_session=detach)
        if not detach:
            atexit.register(self.stop)

    @property
    def web_url(self) -> str | None:
        if self.web_port is None:
            return None
        return f"http://{_host(self.bind)}:{self.web_port}/?url={quote(self.url, safe='')}"

    def wait_ready(self, timeout: float = 20.0) -> None:
        """Return once the port accepts connections; DalogError if the child exits."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                err = self.proc.stderr.read().decode(errors="replace") if self.proc.stderr \
                    else ""
                last = ([ln for ln in err.splitlines() if ln.strip()] or ["exited"])[-1]
                raise DalogError(f"rerun on {self.bind}:{self.port}: {_plain(last)}")
            if listening(_host(self.bind), self.port):
                return
            time.sleep(0.1)
        self.stop()
        raise DalogError(f"rerun on {self.bind}:{self.port}: not listening after "
                         f"{timeout:.0f} s")

    def stop(self) -> None:
        """Terminate the child (idempotent)."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stderr is not None:
            self.proc.stderr.close()


def _plain(line: str) -> str:
    """A log line of rerun without its ANSI colours and timestamp."""
    import re

    line = re.sub(r"\x1b\[[0-9;]*m", "", line)
    return re.sub(r"^\S+Z\s+\w+\s+", "", line).strip()


def check_port(bind: str, port: int) -> None:
    """One line (DalogError) if something already listens on ``bind:port``."""
    if listening(_host(bind), port):  # (rerun's child would fail, and we would stream
        raise DalogError(                 # into whatever holds the port)
            f"port {port} on {bind} is in use by another program (another dalog view or "
            "rerun?): stop it, or give another port")


def start_server(*, bind: str = DEFAULT_BIND, grpc_port: int = 9876, web: bool = False,
                 web_port: int = 9090, memory_limit: str = "25%") -> RerunProcess:
    """A rerun gRPC server (``web``: also the web viewer) bound to ``bind``, ready."""
    for p in (grpc_port, *([web_port] if web else [])):
        check_port(bind, p)
    args = (["--serve-web", "--web-viewer-port", str(web_port)] if web
            else ["--serve-grpc"])
    server = RerunProcess([*args, "--server-memory-limit", memory_limit], bind=bind,
                          port=grpc_port, web_port=web_port if web else None)
    server.wait_ready()
    return server


def start_viewer(*, bind: str = DEFAULT_BIND, port: int = 9876) -> str:
    """The address of a native viewer on ``port``: the one already running there, else a
    new one (needs a display), detached so that it outlives this process."""
    if not listening(_host(bind), port):
        RerunProcess(["--expect-data-soon"], bind=bind, port=port, detach=True).wait_ready()
    return url_of(bind, port)


def has_display() -> bool:
    """Whether a native viewer could open a window here."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
