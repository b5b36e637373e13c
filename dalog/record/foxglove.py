"""Foxglove: a live session published as it is recorded, and a layout to look at it.

* :class:`FoxgloveServer` is a Foxglove WebSocket server (the ``foxglove-sdk`` package, the
  optional extra ``dalog[foxglove]``) with one channel per event type, on the same topics,
  with the same JSON Schemas and the same JSON message bytes as the MCAP file
  (:data:`dalog.events.TOPICS`, :func:`dalog.events.codec.schema_bytes`,
  :func:`dalog.events.codec.encode`),
  so a panel configured on a recording works unchanged on a live session and back.
  :meth:`FoxgloveServer.on_event` is a :class:`dalog.record.session.Session` listener.
* :func:`layout` is a Foxglove layout (built with ``foxglove.layouts``, Foxglove's own
  typed layout model) with plots of the selection probabilities by message path and the
  Yes/No walk of Fig. 3; ``docs/foxglove-layout.json`` is :func:`layout_json` and a test
  keeps the two equal (``python -m dalog.record.foxglove docs/foxglove-layout.json`` rewrites it).

Decisions (where the issues are silent):

* Bound to 127.0.0.1 unless told otherwise: a live session is nobody else's business.
* A client that subscribes to ``/session/start`` after the session began is sent the
  session start again (same log time): Foxglove opened late still shows who, which learner
  and which parameters. Every other event is live only (a late client misses what came
  before it; the MCAP file has everything).
* The Yes/No walk is a Foxglove user script in the layout (``/foxglove_script/yes_no_walk``,
  one number per particle): +1 per rewarded Yes-utterance and -1 per rewarded
  No-utterance of each particle, at the reward, with the turn's last (corrected) label; an
  undone reward takes its step back. This is the count the rerun view and the analyses
  draw, computed where Foxglove can plot it by message path.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path
from typing import Any, Final

from dalog import events as ev
from dalog.errors import DalogError
from dalog.events import codec
from dalog.world import default_world

#: Seconds a server with subscribers keeps running after the session's last event, so
#: that the SDK's send queue reaches them (it has no flush; under load the session end
#: was lost in about one test run of four without it).
STOP_GRACE: Final = 0.5

#: The topic the layout's user script publishes the Yes/No walk on.
WALK_TOPIC: Final = "/foxglove_script/yes_no_walk"


def _sdk() -> Any:
    try:
        import foxglove
    except ImportError:
        raise DalogError(
            "the Foxglove live view needs the foxglove-sdk package: "
            "pip install 'dalog[foxglove]'") from None
    return foxglove


class FoxgloveServer:
    """A Foxglove WebSocket server publishing every event of one session.

    ``port`` 0 takes any free port (:attr:`port` says which). Errors starting it (a port
    in use) are one :class:`~dalog.errors.DalogError` line.
    """

    def __init__(self, start: ev.SessionStart, *, port: int = 8765, host: str = "127.0.0.1",
                 name: str | None = None) -> None:
        fg = _sdk()
        self.host = host
        self._start: tuple[ev.SessionStart, int] | None = None
        self._lock = threading.Lock()
        self.subscriptions = 0  # (counted by the listener; read when stopping)
        self._context = fg.Context()
        self._channels: dict[type[ev.Event], Any] = {}
        for cls in ev.EVENT_TYPES:
            schema = fg.Schema(name=ev.schema_name(cls), encoding="jsonschema",
                               data=codec.schema_bytes(cls))
            self._channels[cls] = fg.Channel(ev.TOPICS[cls], schema=schema,
                                             message_encoding="json", context=self._context)
        self._start_topic = ev.TOPICS[ev.SessionStart]
        try:
            self._server = fg.start_server(
                name=name or f"dalog {start.participant}", host=host, port=port,
                context=self._context, server_listener=_listener(self))
        except Exception as exc:  # the SDK raises RuntimeError for a port in use
            raise DalogError(f"cannot serve Foxglove on {host}:{port}: {exc}") from None
        self.port: int = int(self._server.port)

    @property
    def url(self) -> str:
        """The WebSocket URL a Foxglove client opens."""
        return f"ws://{self.host}:{self.port}"

    def on_event(self, event: ev.Event, log_time_ns: int) -> None:
        """Publish ``event`` (a :class:`dalog.record.session.Session` listener)."""
        if isinstance(event, ev.SessionStart):
            with self._lock:
                self._start = (event, log_time_ns)
        self._channels[type(event)].log(codec.encode(event), log_time=log_time_ns)

    def _resend_start(self) -> None:
        with self._lock:
            start = self._start
        if start is not None:
            self._channels[ev.SessionStart].log(codec.encode(start[0]), log_time=start[1])

    def stop(self) -> None:
        """Stop serving (idempotent); with subscribers, after :data:`STOP_GRACE` seconds
        for the last events to reach them."""
        if self.subscriptions > 0:
            time.sleep(STOP_GRACE)
        self._server.stop()


def _listener(server: FoxgloveServer) -> Any:
    """The SDK's server listener: re-sends the session start to a late subscriber."""
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        def on_subscribe(self, client: Any, channel: Any) -> None:
            with server._lock:
                server.subscriptions += 1
            if channel.topic == server._start_topic:
                server._resend_start()

        def on_unsubscribe(self, client: Any, channel: Any) -> None:
            with server._lock:
                server.subscriptions -= 1

    return Listener()


# ------------------------------------------------------------------------------ layout

_WALK_SCRIPT: Final = '''// dalog: the Yes/No walk of Fig. 3, one number per particle
// (+1 per rewarded Yes-utterance, -1 per rewarded No-utterance, with the turn's last
// label; an undone reward takes its step back).
import { Input } from "./types";

type Output = { turn: number; PARTICLE_FIELDS };

export const inputs = ["/utterance", "/correction", "/reward", "/undo"];
export const output = "WALK_TOPIC";

const walk: Record<string, number> = { PARTICLE_ZEROS };
let particle = "";
let label = "";
let last: { particle: string; step: number } | undefined;

export default function script(
  event: Input<"/utterance"> | Input<"/correction"> | Input<"/reward"> | Input<"/undo">,
): Output | undefined {
  const m = event.message as any;
  if (event.topic === "/utterance") {
    particle = m.particle;
    label = m.label;
    last = undefined;
    return undefined;
  }
  if (event.topic === "/correction") {
    if (m.particle) particle = m.particle;
    if (m.label) label = m.label;
    return undefined;
  }
  if (event.topic === "/reward") {
    const step = label === "yes" ? 1 : label === "no" ? -1 : 0;
    if (particle in walk) walk[particle] += step;
    last = { particle, step };
  } else if (event.topic === "/undo" && last !== undefined) {
    if (last.particle in walk) walk[last.particle] -= last.step;
    last = undefined;
  }
  return { turn: m.turn, ...walk } as Output;
}
'''


def _walk_script(particles: tuple[str, ...]) -> str:
    return (_WALK_SCRIPT.replace("PARTICLE_FIELDS", " ".join(f"{p}: number;" for p in particles))
            .replace("PARTICLE_ZEROS", ", ".join(f"{p}: 0" for p in particles))
            .replace("WALK_TOPIC", WALK_TOPIC))


def _plot(title: str, series: list[tuple[str, str]], y_label: str, **extra: Any) -> Any:
    fl = _layouts()
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=path, label=label) for path, label in series],
        y_axis_label=y_label, x_axis_label="log time", show_legend=True,
        legend_display="top", **extra))


def _layouts() -> Any:
    _sdk()
    import foxglove.layouts as fl

    return fl


def _q(block: str, state: str, action: str) -> str:
    return f'/learner/q{{block=="{block}"}}.states.{state}.{action}.p'


def layout(world: ev.World | None = None) -> Any:
    """The Foxglove layout of a session of the paper's world (``foxglove.layouts.Layout``).

    Tab "stepwise": the decision's motion probabilities, P(nod) of every motion state
    (before and after a split), P(nee) of the speech states, and the Yes/No walk. Tab
    "switching": P(recall) and P(nee) per particle and the recall probability. Tab
    "camera & sound" (a study session's side streams): the camera on ``/camera``, the
    sound on ``/audio`` with the notes and utterance spans as they came. Tab "messages":
    the last decision and session start as they arrived.
    """
    fl = _layouts()
    w = world or default_world()
    ps = w.particles
    motion = _plot("Decision: motion probabilities",
                   [(f"/decision.blocks.motion.probabilities.{a}", f"P({a})")
                    for a in ("nod", "shake", "none")], "probability",
                   min_y_value=0, max_y_value=1)
    nod = _plot("Learner: P(nod) per motion state",
                [(_q("motion", k, "nod"), k) for p in ps for k in (p, f"{p}_yes", f"{p}_no")],
                "P(nod)", min_y_value=0, max_y_value=1)
    nee = _plot("Learner: P(nee) per speech state",
                [(_q("speech", k, "nee"), k) for p in ps for k in (p, f"{p}_yes", f"{p}_no")],
                "P(nee)", min_y_value=0, max_y_value=1)
    walk = _plot("Yes minus No utterances per particle (Fig. 3)",
                 [(f"{WALK_TOPIC}.{p}", p) for p in ps], "Yes − No")
    recall = _plot("Learner: P(recall) per particle",
                   [(_q("process", p, "recall"), p) for p in ps], "P(recall)",
                   min_y_value=0, max_y_value=1)
    sw_nee = _plot("Learner: P(nee) per particle",
                   [(_q("speech", p, "nee"), p) for p in ps], "P(nee)",
                   min_y_value=0, max_y_value=1)
    recall_p = _plot("Decision: recall probability (memory)",
                     [("/decision.recall_probability", "P(word | object)")], "probability",
                     min_y_value=0, max_y_value=1)

    def split(direction: str, *items: Any) -> Any:
        return fl.SplitContainer(direction=direction,
                                 items=[fl.SplitItem(content=c) for c in items])

    stepwise = split("column", split("row", motion, walk), split("row", nod, nee))
    switching = split("column", split("row", recall, walk), split("row", sw_nee, recall_p))
    media = split("column", split("row", fl.ImagePanel(
        title="camera", config=fl.ImageConfig(image_mode=fl.ImageModeConfig(
            image_topic="/camera"))), fl.AudioPanel(
                title="sound", config=fl.AudioConfig(topic="/audio"))),
        split("row", fl.RawMessagesPanel(config=fl.RawMessagesConfig(
            topic_path="/note")), fl.RawMessagesPanel(config=fl.RawMessagesConfig(
                topic_path="/utterance/span"))))
    messages = split("row", fl.RawMessagesPanel(config=fl.RawMessagesConfig(
        topic_path="/decision")), fl.RawMessagesPanel(config=fl.RawMessagesConfig(
            topic_path="/session/start")))
    return fl.Layout(
        content=fl.TabContainer(tabs=[
            fl.TabItem(title="stepwise", content=stepwise),
            fl.TabItem(title="switching", content=switching),
            fl.TabItem(title="camera & sound", content=media),
            fl.TabItem(title="messages", content=messages)]),
        user_scripts={"yes_no_walk": fl.UserScript(name="Yes/No walk",
                                                   source_code=_walk_script(ps))})


def layout_json(world: ev.World | None = None) -> str:
    """:func:`layout` as the JSON text of ``docs/foxglove-layout.json`` (indented)."""
    import json

    return json.dumps(json.loads(layout(world).to_json()), indent=2, ensure_ascii=False) + "\n"


if __name__ == "__main__":  # python -m dalog.record.foxglove docs/foxglove-layout.json
    Path(sys.argv[1]).write_text(layout_json(), encoding="utf-8")
