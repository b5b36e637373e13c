"""Bounds hold before any work starts, each a one-line error (real subprocesses): an
integer over 2**53 - 1 in a file (turn 2**63 must not crash ``table``), ``replay --seed``
over 2**53 - 1, a persona file with ``"turns": 1e30``. (``simulate --turns 10**20``:
tests/replication/test_simulate_cli.py; ``sweep --grid alpha=0.01:1:1000000000``:
tests/replay/test_sweep.py; metadata nested 5,000 deep: tests/mcap/test_mcap_hostile.py.)"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import msgspec
import pytest
import violations
from mcap.writer import CompressionType, Writer

from dalog import events as ev
from dalog.teachers import load_persona, persona_to_json


def _dalog(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "dalog", *argv], capture_output=True,
                          text=True, timeout=300)


def _one_line(proc: subprocess.CompletedProcess[str], *fragments: str) -> str:
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode != 0 and "Traceback" not in proc.stderr, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("dalog: error: "), proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def _with_turn(path: Path, turn: int) -> Path:
    """The base recording with turn 3's perception at ``turn`` (raw mcap: no dalog
    writer in between, which would refuse it)."""
    events = [msgspec.structs.replace(e, seq=i) for i, e in enumerate(violations.base())]
    with open(path, "wb") as f:
        w = Writer(f, use_chunking=True, compression=CompressionType.ZSTD)
        w.start("dalog", "test")
        channels: dict[str, int] = {}
        for i, e in enumerate(events):
            topic = ev.TOPICS[type(e)]
            if topic not in channels:
                sid = w.register_schema(ev.schema_name(type(e)), "jsonschema", b"{}")
                channels[topic] = w.register_channel(topic, "json", sid)
            data = msgspec.json.encode(e)
            if isinstance(e, ev.Perception) and e.turn == 3:
                data = data.replace(b'"turn":3', b'"turn":%d' % turn)
            w.add_message(channels[topic], i, data, i)
        w.finish()  # type: ignore[no-untyped-call]
    return path


@pytest.mark.parametrize("turn", [2**53, 2**63, 2**64 + 5])
@pytest.mark.parametrize("argv", [("info",), ("table", "outcomes"), ("table", "curves")],
                         ids=" ".join)
def test_a_turn_over_2_53_in_a_file_is_one_line(
        tmp_path: Path, turn: int, argv: tuple[str, ...]) -> None:
    path = _with_turn(tmp_path / "big.mcap", turn)
    _one_line(_dalog(*argv, str(path)), str(path), "$.turn", str(ev.MAX_SAFE_INT))


@pytest.mark.parametrize("seed", [2**53, 2**63, 9223372036854775808, 2**64])
def test_replay_refuses_a_seed_over_2_53_and_writes_nothing(tmp_path: Path, seed: int) -> None:
    src = violations.write(tmp_path / "a.mcap", violations.base())
    out = tmp_path / "b.mcap"
    _one_line(_dalog("replay", str(src), "-o", str(out), "--seed", str(seed)),
              "--seed", "2**53")
    assert not out.exists()


@pytest.mark.parametrize("turns", [1e30, 2**63, 10**20, -1])
def test_a_persona_file_with_absurd_turns_is_one_line(tmp_path: Path, turns: float) -> None:
    persona = json.loads(persona_to_json(load_persona("S1")))
    persona["turns"] = turns
    p = tmp_path / "huge.json"
    p.write_text(json.dumps(persona))
    out = tmp_path / "x.mcap"
    _one_line(_dalog("simulate", "--teacher", str(p), "-o", str(out)), str(p), "$.turns")
    assert not out.exists()
