"""Foxglove reads what dalog writes and sees what dalog records, live.

Protects: every message of the committed recordings and of a live recording validates, in
Node, against its channel's JSON Schema with ajv (draft 2020-12) as Foxglove would (and an
invalid one is caught); ``record --foxglove`` publishes every event of a session over the
Foxglove WebSocket protocol on the file's topics and schemas, bound to 127.0.0.1;
``docs/foxglove-layout.json`` is the generated layout and every message path in it names
a topic and fields that exist.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import os
import re
import shutil
import socket
import struct
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from dalog import Session
from dalog import events as ev
from dalog.events import codec
from dalog.mcap import RecordingWriter, read_events

from node_packages import NODE_DIR, installed

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "CI": "1", "COLUMNS": "200"}


# ------------------------------------------------------------------------ ajv in Node


@pytest.fixture(scope="module")
def node_validator() -> Path:
    """tests/node's validate.mjs, its locked npm packages installed (node_packages)."""
    return installed() / "validate.mjs"


def _validate(script: Path, files: list[Path]) -> tuple[int, list[dict[str, Any]]]:
    proc = subprocess.run(["node", str(script), *map(str, files)], capture_output=True,
                          text=True, timeout=300, cwd=NODE_DIR)
    assert proc.stderr.strip() == "" or proc.returncode != 0, proc.stderr
    return proc.returncode, [json.loads(line) for line in proc.stdout.splitlines()]


def _live_recording(path: Path) -> None:
    c = itertools.count(1_700_000_000_000_000_000, 250_000_000)
    with Session(path, participant="N1", seed=2**53 - 1, clock=lambda: next(c)) as s:
        for obj, text, r in [("apple", "ringo da yo", 1), ("banana", "ringo desu ka", -1),
                             ("apple", "banana da ne", -1), ("banana", "banana da yo", 1)]:
            s.perceive(obj, confidence=0.75)
            s.hear(text)
            s.reward(r)
        s.undo(reason="mis-keyed")
        s.correct(text="ringo da yo", reason="misheard")
        s.reward(-1)


def test_every_message_of_the_recordings_and_a_live_one_validates_in_node(
        node_validator: Path, tmp_path: Path) -> None:
    live = tmp_path / "live.mcap"
    _live_recording(live)
    files = [*sorted((ROOT / "recordings").glob("*.mcap")), live]
    code, results = _validate(node_validator, files)
    assert code == 0, results
    assert [Path(r["file"]).name for r in results] == [f.name for f in files]
    for f, r in zip(files, results, strict=True):
        assert r["invalid"] == 0 and r["errors"] == [], r
        assert r["messages"] == sum(1 for _ in read_events(f))  # Node saw every message
    topics = results[-1]["topics"]
    assert topics["/undo"] == 1 and topics["/correction"] == 1 and topics["/session/end"] == 1


def test_the_node_validator_catches_a_message_its_schema_refuses(
        node_validator: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    start = next(read_events(ROOT / "recordings" / "yes-only-stepwise.mcap"))
    wrong = ev.Perception(seq=1, turn=1, object="apple", source="camera", confidence=2.0)
    with RecordingWriter(bad, mode="durable", validate=False) as w:
        w.write(start, 1)
        w.write(wrong, 2)
    code, results = _validate(node_validator, [bad])
    assert code == 1 and results[0]["invalid"] == 1
    assert "confidence" in results[0]["errors"][0] or "maximum" in results[0]["errors"][0]


# ------------------------------------------------------------------ live over WebSocket


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


async def _subscribe_and_drive(url: str, proc: subprocess.Popen[bytes], lines: bytes
                               ) -> list[tuple[str, bytes]]:
    """Subscribe to every channel, then let the robot talk; (topic, message bytes) received."""
    import websockets

    got: list[tuple[str, bytes]] = []
    channels: dict[int, str] = {}
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"],  # type: ignore[list-item]
                                  max_size=None) as ws:
        assert ws.subprotocol == "foxglove.sdk.v1"

        async def receive(until_idle: float) -> None:
            while True:
                try:
                    m = await asyncio.wait_for(ws.recv(), until_idle)
                except (TimeoutError, websockets.ConnectionClosed):
                    return
                if isinstance(m, str):
                    o = json.loads(m)
                    if o["op"] == "advertise":
                        new = {c["id"]: c["topic"] for c in o["channels"]}
                        for c in o["channels"]:  # the file's schemas, as advertised
                            assert c["encoding"] == "json" and c["schemaEncoding"] == "jsonschema"
                        channels.update(new)
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": i, "channelId": i} for i in new]}))
                elif m[0] == 1:  # message data: opcode, subscription id, log time, payload
                    (sub,) = struct.unpack_from("<I", m, 1)
                    got.append((channels[sub], bytes(m[13:])))

        await receive(1.0)
        assert proc.stdin is not None
        proc.stdin.write(lines)
        proc.stdin.close()
        await receive(2.0)
    return got


def test_record_foxglove_publishes_every_event_on_the_files_topics(tmp_path: Path) -> None:
    pytest.importorskip("foxglove")
    port = _free_port()
    f = tmp_path / "fox.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "dalog", "record", "--jsonl", "--foxglove",
                             "--foxglove-port", str(port), "-o", str(f), "-p", "W1",
                             "--seed", "4"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=ENV)
    assert proc.stdout is not None and proc.stderr is not None
    assert json.loads(proc.stdout.readline())["type"] == "ready"
    lines = "".join(json.dumps(o) + "\n" for o in [
        {"type": "perception", "object": "apple"}, {"type": "utterance", "text": "ringo da yo"},
        {"type": "reward", "value": 1}, {"type": "undo"}, {"type": "reward", "value": -1},
        {"type": "perception", "object": "banana"},
        {"type": "utterance", "text": "ringo desu ka"},
        {"type": "correction", "target": "utterance", "text": "banana desu ka"},
        {"type": "reward", "value": 1}, {"type": "end"}]).encode()
    got = asyncio.run(_subscribe_and_drive(f"ws://127.0.0.1:{port}", proc, lines))
    proc.wait(30)
    stderr = proc.stderr.read().decode()
    assert proc.returncode == 0, stderr
    assert f"ws://127.0.0.1:{port}" in stderr
    recorded = list(read_events(f))
    # every event, in order, the same bytes as in the file (the start re-sent on subscribe)
    assert [(ev.TOPICS[type(e)], codec.encode(e)) for e in recorded] == got


def test_the_foxglove_server_listens_on_loopback_only(tmp_path: Path) -> None:
    pytest.importorskip("foxglove")
    c = itertools.count(1, 1)
    with Session(tmp_path / "l.mcap", participant="L", seed=1, foxglove=0,
                 clock=lambda: next(c)) as s:
        port = s.foxglove.port
        assert s.foxglove.url == f"ws://127.0.0.1:{port}"
        assert listening_addresses(port) in (["127.0.0.1"], None)


def listening_addresses(port: int) -> list[str] | None:
    """The local addresses listening on TCP ``port`` (None: ``ss`` is not installed)."""
    if shutil.which("ss") is None:
        return None
    out = subprocess.run(["ss", "-ltnH", f"sport = :{port}"], capture_output=True, text=True,
                         check=True)
    return sorted({line.split()[3].rsplit(":", 1)[0] for line in out.stdout.splitlines()})


# ---------------------------------------------------------------------------- layout


def _schema_fields(schema: dict[str, Any], parts: list[str]) -> bool:
    """True if the dotted ``parts`` lead to a field of ``schema`` (maps by any key)."""
    defs = schema.get("$defs", {})
    node: dict[str, Any] = schema
    for part in parts:
        while True:
            if "$ref" in node:
                node = defs[node["$ref"].split("/")[-1]]
            elif "anyOf" in node:
                node = next(n for n in node["anyOf"] if n.get("type") != "null")
            else:
                break
        if part in node.get("properties", {}):
            node = node["properties"][part]
        elif isinstance(node.get("additionalProperties"), dict):
            node = node["additionalProperties"]
        else:
            return False
    return True


def _plot_paths(node: Any) -> Any:
    if isinstance(node, dict):
        if node.get("panelType") == "Plot":
            yield from (p["value"] for p in node["config"]["paths"])
        for v in node.values():
            yield from _plot_paths(v)
    elif isinstance(node, list):
        for v in node:
            yield from _plot_paths(v)


def test_the_shipped_layout_is_the_generated_one_and_every_path_exists() -> None:
    pytest.importorskip("foxglove")
    from dalog.record.foxglove import WALK_TOPIC, layout_json
    from dalog.world import default_world

    text = (ROOT / "docs" / "foxglove-layout.json").read_text(encoding="utf-8")
    assert text == layout_json()
    layout = json.loads(text)
    assert layout["version"] == 1 and layout["content"]["type"] == "tabs"
    script = layout["userScripts"]["yes_no_walk"]["sourceCode"]
    assert f'output = "{WALK_TOPIC}"' in script
    paths = list(_plot_paths(layout))
    assert len(paths) >= 20
    topics = {ev.TOPICS[cls]: cls for cls in ev.EVENT_TYPES}
    particles = default_world().particles
    for path in paths:
        m = re.fullmatch(r'(/[a-z/_]+?)(\{block=="[a-z]+"\})?\.(.+)', path)
        assert m is not None, path
        topic, _, rest = m.groups()
        if topic == WALK_TOPIC:
            assert rest in particles
            continue
        assert topic in topics, path
        schema = json.loads(codec.schema_bytes(topics[topic]))
        assert _schema_fields(schema, rest.split(".")), path
    assert "/decision.blocks.motion.probabilities.nod" in paths
    assert '/learner/q{block=="motion"}.states.ka_yes.nod.p' in paths


def _panels(node: object) -> Iterator[dict[str, Any]]:
    if isinstance(node, dict):
        if node.get("type") == "panel":
            yield node
        for v in node.values():
            yield from _panels(v)
    elif isinstance(node, list):
        for v in node:
            yield from _panels(v)


def test_the_layout_shows_a_study_session_s_camera_and_sound() -> None:
    """An Image panel on /camera and an Audio panel on /audio, the side streams' own
    topics (with Foxglove's schemas), and the notes beside them."""
    from dalog.events import side

    layout = json.loads((ROOT / "docs" / "foxglove-layout.json").read_text(encoding="utf-8"))
    panels = {p["panelType"]: p for p in _panels(layout)}
    assert panels["Image"]["config"]["imageMode"]["imageTopic"] == "/camera"
    assert panels["Audio"]["config"]["topic"] == "/audio"
    assert {"/camera", "/audio"} <= side.MEDIA_TOPICS
    raw = [p["config"]["topicPath"] for p in _panels(layout) if p["panelType"] == "RawMessages"]
    assert "/note" in raw and "/utterance/span" in raw
