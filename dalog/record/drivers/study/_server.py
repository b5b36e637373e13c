"""The study station's web server: two pages and their WebSocket, on one local port.

Starlette on uvicorn (the ``dalog[study]`` extra), in the main thread's event loop, so
every session call runs where dalog's signal handling holds (a Ctrl-C or SIGTERM is held
until the group being written is whole; the session then ends as ``interrupted``).
uvicorn's own signal handlers are left out for that reason.

* ``GET /``: the participant page; ``GET /console``: the experimenter console;
  ``/static/...``: their scripts and style; ``/robot.json`` and ``/clips/NAME``: the
  robot's behaviours config and its sound clips (from ``dalog/data``).
* ``GET /session.json``: the session id, the participant, the interface language.
* ``WS /ws``: one connection per page. Text messages are the pages' JSON messages
  (:mod:`~dalog.record.drivers.study._station`); ``hello``, ``ping`` and ``take_control``
  are answered at once and never recorded. Binary messages are media.

After every message that changed something, every connected page is sent the state
(``{"type": "state", ...}``), so the console's plots follow each reward at once. The
server stops when the session has ended (an ``end`` or an ``abort``) and its last state
has been sent, or on Ctrl-C / SIGTERM.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import secrets
import sys
import time
from collections.abc import Callable, Coroutine, Iterator
from importlib import resources
from pathlib import Path
from typing import Any, Final

from dalog.errors import DalogError, StorageError
from dalog.record.drivers._behaviours import Behaviours
from dalog.record.drivers.study._station import PageError, Station, split_binary
from dalog.record.session import EndReason, Session

PAGES: Final = resources.files("dalog.record.drivers.study").joinpath("pages")
_TYPES: Final = {".html": "text/html; charset=utf-8", ".js": "text/javascript",
                 ".css": "text/css", ".svg": "image/svg+xml"}
#: The largest WebSocket message a page may send (a frame with its header).
MAX_WS_MESSAGE: Final = 2 << 20


def new_sid() -> str:
    """A session id for the pages (random: a tab of an earlier session never matches)."""
    return secrets.token_hex(8)


class Hub:
    """The connected pages' sockets and what goes to them."""

    def __init__(self, station: Station) -> None:
        self.station = station
        self.sockets: dict[str, Any] = {}
        self.done = asyncio.Event()

    async def send(self, ws: Any, obj: dict[str, Any]) -> None:
        with contextlib.suppress(Exception):  # a page gone mid-send is a disconnect
            await ws.send_text(json.dumps(obj, separators=(",", ":")))

    async def broadcast(self) -> None:
        snap = {"type": "state", **self.station.snapshot()}
        await asyncio.gather(*(self.send(ws, snap) for ws in list(self.sockets.values())))

    async def broadcast_bytes(self, data: bytes) -> None:
        async def one(ws: Any) -> None:
            with contextlib.suppress(Exception):
                await ws.send_bytes(data)

        await asyncio.gather(*(one(ws) for ws in list(self.sockets.values())))


def build_app(station: Any, behaviours: Behaviours, language: str, camera_fps: float,
              video: str, on_end: Callable[[EndReason], None]) -> tuple[Any, Hub]:
    """``station``: a :class:`Station`, or a replay's read-only one (:mod:`._replay`)."""
    """The Starlette application of one station (and its hub of sockets)."""
    from starlette.applications import Starlette
    from starlette.responses import JSONResponse, Response
    from starlette.routing import Route, WebSocketRoute
    from starlette.websockets import WebSocket, WebSocketDisconnect

    hub = Hub(station)
    robot = json.dumps({"motions": {k: {"axis": m.axis, "keyframes": m.keyframes}
                                    for k, m in behaviours.motions.items()},
                        "speeches": {k: {"bubble": s.bubble, "clip": s.clip}
                                     for k, s in behaviours.speeches.items()}})
    clips = {sp.clip for sp in behaviours.speeches.values() if sp.clip}

    def page(name: str) -> Callable[[Any], Any]:
        async def serve(request: Any) -> Response:
            return Response(PAGES.joinpath(name).read_bytes(), media_type=_TYPES[
                Path(name).suffix], headers={"Cache-Control": "no-store"})
        return serve

    async def static(request: Any) -> Response:
        name = request.path_params["name"]
        if "/" in name or Path(name).suffix not in _TYPES or not PAGES.joinpath(name
                                                                              ).is_file():
            return Response("not found", status_code=404)
        response: Response = await page(name)(request)
        return response

    async def session_info(request: Any) -> Response:
        return JSONResponse({**station.info(), "language": language,
                             "camera_fps": camera_fps, "video": video})

    async def robot_json(request: Any) -> Response:
        return Response(robot, media_type="application/json")

    async def clip(request: Any) -> Response:
        name = request.path_params["name"]
        if name not in clips:
            return Response("not found", status_code=404)
        data = resources.files("dalog").joinpath("data", name).read_bytes()
        return Response(data, media_type="audio/wav" if name.endswith(".wav") else
                        "audio/ogg")

    async def socket(ws: WebSocket) -> None:
        await ws.accept()
        client: str | None = None
        try:
            while True:
                raw = await ws.receive()
                if raw["type"] == "websocket.disconnect":
                    break
                if raw.get("bytes") is not None:
                    changed = media(client, raw["bytes"])
                else:
                    client, changed = await text(ws, client, raw.get("text") or "")
                if changed:
                    await hub.broadcast()
                if station.end_reason is not None and not station.closed:
                    on_end(station.end_reason)
                    await hub.broadcast()
                    hub.done.set()
        except WebSocketDisconnect:
            pass
        finally:
            if client is not None and hub.sockets.get(client) is ws:
                del hub.sockets[client]
                station.disconnect(client)
                await hub.broadcast()

    def media(client: str | None, data: bytes) -> bool:
        if client is None:
            return False
        try:
            header, payload = split_binary(data)
            station.media(client, header, payload)
            return False  # (the counts reach the pages with the next state)
        except StorageError as exc:
            station.page_error(client, str(exc))
            station.end_reason = "interrupted"
            return True
        except DalogError as exc:
            station.page_error(client, str(exc))
            return True

    async def text(ws: WebSocket, client: str | None, data: str
                   ) -> tuple[str | None, bool]:
        try:
            msg = json.loads(data)
        except ValueError:
            await hub.send(ws, {"type": "error", "message": "a message that is not JSON"})
            return client, False
        kind = msg.get("type") if isinstance(msg, dict) else None
        try:
            if kind == "ping":
                t1 = time.time_ns()
                await hub.send(ws, {"type": "pong", "t0": msg.get("t0"), "t1": t1,
                                    "t2": time.time_ns()})
                return client, False
            if kind == "hello":
                reply = station.hello(msg)
                client = str(msg["client"])
                old = hub.sockets.get(client)
                hub.sockets[client] = ws
                if old is not None and old is not ws:
                    with contextlib.suppress(Exception):
                        await old.close(4000, "the page connected again elsewhere")
                await hub.send(ws, reply)
                return client, True
            if client is None:
                raise PageError("say hello first")
            if kind == "take_control":
                station.take_control(client)
                return client, True
            replies = station.message(client, msg)
        except DalogError as exc:
            if client is not None:
                station.page_error(client, str(exc))
            await hub.send(ws, {"type": "error", "message": str(exc)})
            return client, client is not None
        for reply in replies:
            await hub.send(ws, reply)
        return client, True

    app = Starlette(routes=[
        Route("/", page("participant.html")),
        Route("/console", page("console.html")),
        Route("/static/{name}", static),
        Route("/session.json", session_info),
        Route("/robot.json", robot_json),
        Route("/clips/{name}", clip),
        WebSocketRoute("/ws", socket),
    ])
    return app, hub


def check_free(host: str, port: int) -> None:
    """One line, before uvicorn tries (and logs its own lines), for a port in use."""
    import socket

    if port == 0:
        return
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError as exc:
            raise DalogError(f"cannot serve the study on {host}:{port}: "
                             f"{exc.strerror or exc} (--port 0 picks a free one)") from None


def _server(app: Any, host: str, port: int) -> Any:
    import uvicorn

    check_free(host, port)
    class Server(uvicorn.Server):
        @contextlib.contextmanager
        def capture_signals(self) -> Iterator[None]:  # dalog's signal handling stays
            yield

    config = uvicorn.Config(app, host=host, port=port, ws="websockets-sansio", lifespan="off",
                            log_level="critical", ws_max_size=MAX_WS_MESSAGE,
                            ws_ping_interval=5.0, ws_ping_timeout=10.0)
    return Server(config)


def addresses(host: str, port: int) -> tuple[str, str]:
    """The participant page's and the console's addresses."""
    shown = f"[{host}]" if ":" in host else host
    return f"http://{shown}:{port}/", f"http://{shown}:{port}/console"


def serve(session: Session, behaviours: Behaviours, *, host: str = "127.0.0.1",
          port: int = 8765, language: str = "ja", camera_fps: float = 5.0,
          video: str = "auto", sid: str | None = None,
          announce: Callable[[str, str], None] | None = None) -> EndReason:
    """Run the station until the session ends (returns how: the caller closes the
    session with it) or a signal interrupts it (KeyboardInterrupt propagates)."""
    station = Station(session, sid or new_sid())
    ended: list[EndReason] = []

    def on_end(reason: EndReason) -> None:
        ended.append(reason)
        session.close(reason)

    app, hub = build_app(station, behaviours, language, camera_fps, video,
                         on_end)
    server = _server(app, host, port)

    async def main() -> None:
        task = await _started(server, host, port, announce)
        done = asyncio.create_task(hub.done.wait())
        await asyncio.wait({task, done}, return_when=asyncio.FIRST_COMPLETED)
        await asyncio.sleep(0.3)  # the last state reaches the pages
        server.should_exit = True
        await task

    _run(main(), host, port)
    return ended[0] if ended else ("interrupted" if session.core.awaiting_reward
                                   else "completed")


def serve_replay(path: Path, behaviours: Behaviours, *, host: str = "127.0.0.1",
                 port: int = 8765, language: str = "ja", speed: float = 1.0,
                 announce: Callable[[str, str], None] | None = None) -> None:
    """Play ``path`` back in the two pages (:mod:`._replay`) until Ctrl-C or SIGTERM
    (KeyboardInterrupt propagates); playing begins when a console connects (open the
    participant page first to see the robot from the first turn)."""
    from dalog.mcap import session_start
    from dalog.record.drivers.study._replay import ReplayStation, play

    station = ReplayStation(path, session_start(path), new_sid())
    app, hub = build_app(station, behaviours, language, 0.0, "auto", lambda reason: None)
    server = _server(app, host, port)

    async def main() -> None:
        task = await _started(server, host, port, announce)
        while not any(p.role == "console" and p.connected for p in station.pages.values()):
            await asyncio.sleep(0.05)
        await play(station, hub.broadcast, hub.broadcast_bytes, speed=speed)
        await task

    _run(main(), host, port)


async def _started(server: Any, host: str, port: int,
                   announce: Callable[[str, str], None] | None) -> asyncio.Task[None]:
    """The server's task, once it listens and its addresses are announced."""
    task = asyncio.create_task(server.serve())
    while not server.started:
        if task.done():
            task.result()
            raise DalogError(f"the study server did not start on {host}:{port}")
        await asyncio.sleep(0.02)
    bound = server.servers[0].sockets[0].getsockname()[1]
    (announce or _print)(*addresses(host, bound))
    return task


def _run(main: Coroutine[Any, Any, None], host: str, port: int) -> None:
    """Run the server's coroutine; a port it cannot take is one line."""
    try:
        asyncio.run(main)
    except OSError as exc:
        raise DalogError(f"cannot serve on {host}:{port}: {exc.strerror or exc}") from None
    except SystemExit:  # uvicorn exits when it cannot bind
        raise DalogError(f"cannot serve on {host}:{port} (in use?)") from None


def _print(participant: str, console: str) -> None:
    sys.stdout.write(f"participant page  {participant}\nexperimenter      {console}\n")
    sys.stdout.flush()
