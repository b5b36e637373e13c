"""The study station's session: page messages in, the same session core as ``dalog record``.

:class:`Station` holds one :class:`~dalog.record.session.Session` and everything the
pages add around it, with no socket and no clock of its own (the server passes each
message and the session's clock): which pages are connected, which console controls, the
sequencing of every page (:mod:`~dalog.record.drivers._sequence`), each page's clock
offset (:mod:`~dalog.record.drivers._clock`), and what the pages show
(:mod:`~dalog.record.drivers.study._view`).

A page message is JSON: ``{"sid", "client", "seq", "type", ...}``. The turn inputs
(``perception``, ``utterance``, ``reward``, ``undo``, ``correction``) are the line
protocol's own objects, carried out by :func:`dalog.record.drivers.jsonl.handle`: there is
one turn protocol. The others: ``note`` (``text``), ``abort`` (``reason``), ``end``,
``media`` (``medium``, ``state``, ``device``, ``encoding``, ``detail``: a camera or
microphone granted, refused, unavailable or stopped), ``span`` (``start``, ``end``: page
clock, ns: where the turn's utterance is in the sound) and ``clock`` (``pings``: the
connect pings, ``[sent, received, replied, returned]`` each). Who may send what:

* the **participant page**: perception, utterance, reward, media, span, clock;
* the **controlling console** (the first console to connect; after it closed, another
  may take control): every type but media, span and clock;
* another console: nothing (read-only; it sees everything).

Every message is acknowledged (``{"type": "ack", "seq": N}``, after its replies); a refused
one gets ``{"type": "error", "seq": N, "message": ...}`` too, which every console also
shows. A repeat is dropped and acknowledged again, never applied twice.

Media arrive as binary messages (:func:`split_binary`): a header (``sid``, ``client``,
``seq`` counted apart from the inputs, ``kind`` ``frame`` or ``audio``, ``t`` the capture
time on the page's clock in ns, ``fmt``, and for sound ``rate`` and ``channels``) and the
bytes. A repeated frame is dropped; a frame lost while a page reconnects is not asked for
again (the inputs are never lost; the media may have a gap, visible in their times).
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Final, Literal

from dalog.errors import DalogError, ProtocolError, StorageError
from dalog.events.types import LIMITS
from dalog.record.drivers import jsonl
from dalog.record.drivers._clock import Offset, Ping, estimate
from dalog.record.drivers._sequence import Sequencer, Verdict
from dalog.record.drivers.study._view import StudyView
from dalog.record.session import EndReason, Session

Role = Literal["participant", "console"]
TURN_INPUTS: Final = frozenset({"perception", "utterance", "reward", "undo", "correction"})
_MAY: Final[dict[str, frozenset[str]]] = {
    "participant": frozenset({"perception", "utterance", "reward", "media", "span",
                              "clock"}),
    "console": TURN_INPUTS | {"note", "abort", "end"},
}
#: The longest header of a binary media message (bytes).
MAX_HEADER: Final = 4096


class PageError(DalogError):
    """A page message that cannot be carried out (one line; the session goes on)."""


def split_binary(data: bytes) -> tuple[dict[str, Any], bytes]:
    """A binary media message: a 4-byte big-endian header length, the JSON header, the
    bytes."""
    if len(data) < 4:
        raise PageError("a binary message shorter than its header length")
    (n,) = struct.unpack_from(">I", data)
    if not 2 <= n <= MAX_HEADER or 4 + n > len(data):
        raise PageError(f"a binary message with a header of {n} bytes (2 to {MAX_HEADER}, "
                        "within the message)")
    try:
        header = json.loads(data[4:4 + n])
    except ValueError:
        raise PageError("a binary message whose header is not JSON") from None
    if not isinstance(header, dict):
        raise PageError("a binary message whose header is not a JSON object")
    return header, data[4 + n:]


@dataclass
class Page:
    """A page of the station: its client id, role, and whether it is connected now."""

    client: str
    role: Role
    connected: bool = False
    label: str = ""


@dataclass
class Station:
    """One study session and its pages (see the module doc)."""

    session: Session
    sid: str
    pages: dict[str, Page] = field(default_factory=dict)
    controller: str | None = None
    offsets: dict[str, Offset] = field(default_factory=dict)
    media_last: dict[str, int] = field(default_factory=dict)
    media_counts: dict[str, int] = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)
    notes: list[dict[str, Any]] = field(default_factory=list)
    end_reason: EndReason | None = None

    def __post_init__(self) -> None:
        self.sequencer = Sequencer(self.sid)
        self.view = StudyView(self.session.core.start)
        self.session.add_listener(self.view.on_event)

    # -- pages ------------------------------------------------------------------
    def hello(self, msg: dict[str, Any]) -> dict[str, Any]:
        """A page (re)connects: its resume point and its standing (read-only or not)."""
        role = msg.get("role")
        if role not in ("participant", "console"):
            raise PageError(f"a page's role is participant or console (got {role!r})")
        outcome = self.sequencer.hello(msg.get("sid"), msg.get("client"))
        if outcome.verdict is Verdict.FOREIGN:
            raise PageError(outcome.message)
        client = str(msg["client"])
        page = self.pages.setdefault(client, Page(client, role))
        page.connected = True
        if role == "console" and (self.controller is None or self.controller == client):
            self.controller = client
        return {"type": "welcome", "sid": self.sid, "ack": outcome.ack,
                "media_ack": self.media_last.get(client, 0),
                "readonly": self.readonly(client), **self.snapshot()}

    def readonly(self, client: str) -> bool:
        page = self.pages.get(client)
        return page is None or (page.role == "console" and self.controller != client)

    def take_control(self, client: str) -> None:
        """A read-only console takes control once the controlling one is closed."""
        page = self.pages.get(client)
        if page is None or page.role != "console":
            raise PageError("only a console can take control")
        held = self.pages.get(self.controller or "")
        if held is not None and held.connected and held.client != client:
            raise PageError(f"console {held.client} is connected and in control")
        self.controller = client

    def disconnect(self, client: str) -> None:
        """A page closed or lost its connection: the session waits."""
        page = self.pages.get(client)
        if page is not None:
            page.connected = False

    @property
    def closed(self) -> bool:
        """Whether the session has ended (nothing more is recorded)."""
        return self.session.closed

    def info(self) -> dict[str, Any]:
        """What ``/session.json`` tells a page before it connects."""
        start = self.session.core.start
        return {"sid": self.sid, "participant": start.participant,
                "objects": list(start.world.objects), "file": str(self.session.path)}

    def snapshot(self) -> dict[str, Any]:
        """The state every page is sent after each change."""
        session = self.session
        return snapshot_of(self.view, file=session.path, can_undo=session.can_undo,
                           pages=self.pages.values(), controller=self.controller,
                           notes=self.notes, media=self.media_counts, errors=self.errors,
                           closed=session.closed)

    # -- messages ---------------------------------------------------------------
    def message(self, client: str, msg: Any) -> list[dict[str, Any]]:
        """One sequenced page message: the replies to the page (ack last). A refused
        message is acknowledged with an error; nothing it asked for is recorded."""
        if not isinstance(msg, dict):
            raise PageError("a page message must be a JSON object")
        if msg.get("client") != client:
            raise PageError(f"a message of client {msg.get('client')!r} on the connection "
                            f"of {client!r}")
        outcome = self.sequencer.offer(msg.get("sid"), client, msg.get("seq"))
        seq = msg["seq"]
        if outcome.verdict is Verdict.REPEAT:  # (said on the consoles: it should be rare)
            self.errors.append(f"{client} #{seq}: a repeat of a message already applied: "
                               "dropped")
            return [{"type": "ack", "seq": outcome.ack, "repeat": seq}]
        if outcome.verdict is Verdict.GAP:
            return [{"type": "resend", "from": outcome.ack + 1, "message": outcome.message}]
        if outcome.verdict is Verdict.FOREIGN:
            raise PageError(outcome.message)
        replies: list[dict[str, Any]] = []
        try:
            replies = self._apply(client, msg)
        except StorageError as exc:
            self.end_reason = "interrupted"
            replies = [self._error(seq, client, str(exc), fatal=True)]
        except DalogError as exc:
            replies = [self._error(seq, client, str(exc))]
        return [*replies, {"type": "ack", "seq": seq}]

    def _error(self, seq: int, client: str, message: str, fatal: bool = False
               ) -> dict[str, Any]:
        line = f"{client} #{seq}: {message}"
        self.errors.append(line)
        return {"type": "error", "seq": seq, "message": message, "fatal": fatal}

    def page_error(self, client: str, message: str) -> None:
        """An error of a page outside its sequenced messages (shown on the consoles)."""
        self.errors.append(f"{client}: {message}")

    def _apply(self, client: str, msg: dict[str, Any]) -> list[dict[str, Any]]:
        kind = msg.get("type")
        page = self.pages.get(client)
        if page is None:
            raise PageError("say hello first")
        if page.role == "console" and self.readonly(client):
            raise PageError("this console is read-only (another console is in control)")
        if not isinstance(kind, str) or kind not in _MAY[page.role]:
            raise PageError(f"the {page.role} page cannot send {jsonl.shown(kind)}")
        if self.session.closed:
            raise PageError("the session has ended")
        s = self.session
        if kind in TURN_INPUTS:
            body = {k: v for k, v in msg.items() if k not in ("sid", "client", "seq")}
            if kind == "perception":
                body.setdefault("source", "operator")
            return jsonl.handle(s, body)
        if kind == "note":
            n = s.note(_text(msg, "text"), client=client)
            self.notes.append({"turn": n.turn, "kind": n.kind, "text": n.text,
                               "time_ns": s.now()})
        elif kind == "abort":
            reason = _text(msg, "reason")
            if not reason.strip():
                raise PageError("an abort needs a reason")
            s.note(reason, kind="abort", client=client)
            self.notes.append({"turn": s.turn, "kind": "abort", "text": reason,
                               "time_ns": s.now()})
            self.end_reason = "operator_quit"
        elif kind == "end":
            self.end_reason = "completed" if not s.core.awaiting_reward else "operator_quit"
        elif kind == "media":
            jsonl.media_status(s, msg, client=client)
        elif kind == "span":
            offset = self._offset(client)
            start, end = (offset.to_server(_int(msg, k)) for k in ("start", "end"))
            s.speech_span(start, end, client=client)
        elif kind == "clock":
            self._clock(client, msg)
        return []

    def _clock(self, client: str, msg: dict[str, Any]) -> None:
        raw = msg.get("pings")
        if not isinstance(raw, list) or not 1 <= len(raw) <= 64 or not all(
                isinstance(p, list) and len(p) == 4
                and all(isinstance(x, int) and not isinstance(x, bool) for x in p)
                for p in raw):
            raise PageError("clock: pings must be 1 to 64 lists of 4 whole numbers")
        try:
            offset = estimate([Ping(*p) for p in raw])
        except ProtocolError as exc:
            raise PageError(f"clock: {exc}") from None
        self.offsets[client] = offset
        self.session.clock_sync(client, offset.offset_ns, offset.error_bound_ns,
                                offset.pings)

    def _offset(self, client: str) -> Offset:
        offset = self.offsets.get(client)
        if offset is None:
            raise PageError("no clock offset yet: the page sends its pings first")
        return offset

    def media(self, client: str, header: dict[str, Any], payload: bytes) -> bool:
        """A binary media message (see the module doc): recorded, or dropped as a repeat
        (False); a bad one raises a one-line error (MediaError or PageError)."""
        page = self.pages.get(client)
        if page is None or page.role != "participant":
            raise PageError("only the participant page sends media")
        if header.get("sid") != self.sid:
            raise PageError(f"media of session {jsonl.shown(header.get('sid'))}, not of "
                            f"{self.sid!r}: dropped")
        seq = _int(header, "seq")
        if seq <= self.media_last.get(client, 0):
            return False
        kind = header.get("kind")
        capture = self._offset(client).to_server(_int(header, "t"))
        if kind == "frame":
            self.session.frame(payload, fmt=str(header.get("fmt", "jpeg")),
                               capture_ns=capture)
        elif kind == "audio":
            self.session.audio(payload, sample_rate=_int(header, "rate"),
                               channels=_int(header, "channels"), capture_ns=capture,
                               fmt=str(header.get("fmt", "pcm-s16")))
        else:
            raise PageError(f"a media message is a frame or audio (got "
                            f"{jsonl.shown(kind)})")
        self.media_last[client] = seq
        self.media_counts[kind] = self.media_counts.get(kind, 0) + 1
        return True


def snapshot_of(view: StudyView, *, file: object, can_undo: bool, pages: Iterable[Page],
                controller: str | None, notes: list[dict[str, Any]],
                media: dict[str, int], errors: list[str], closed: bool,
                **extra: Any) -> dict[str, Any]:
    """The ``state`` message the pages are sent (of a live station or a replay)."""
    return {"state": {
        **view.state(), "file": str(file), "can_undo": can_undo,
        "pages": [{"client": p.client, "role": p.role, "connected": p.connected,
                   "control": p.client == controller} for p in pages],
        "rows": view.rows, "notes": notes[-20:], "media": dict(media),
        "errors": errors[-5:], "closed": closed, **extra}}


def _text(msg: dict[str, Any], name: str) -> str:
    limit = LIMITS["text"]
    value = msg.get(name, "")
    if not isinstance(value, str) or len(value) > limit:
        raise PageError(f"field '{name}' must be a text of at most {limit} characters")
    return value


def _int(msg: dict[str, Any], name: str) -> int:
    value = msg.get(name)
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value < 2**63:
        raise PageError(f"field '{name}' must be a whole number in [0, 2**63)")
    return value
