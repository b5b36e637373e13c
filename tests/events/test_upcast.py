"""Schema v1 recordings (written by dalog 0.1.0, committed in tests/fixtures/) still read,
verify and replay through the upcaster (dalog.events.upcast)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

from dalog import events as ev
from dalog.errors import ParameterError
from dalog.mcap import read_events, read_messages
from dalog.replay.files import replay_file, verify_file

FIXTURES = Path(__file__).parents[1] / "fixtures"
V1_FILES = sorted(FIXTURES.glob("v1-*.mcap"))


def test_the_fixtures_really_are_schema_v1() -> None:
    """They hold the v1 layout: start and end on one topic '/session', no rng field."""
    assert len(V1_FILES) == 3
    for path in V1_FILES:
        with path.open("rb") as f:
            summary = make_reader(f).get_summary()
        assert summary is not None
        session = [c for c in summary.channels.values() if c.topic == "/session"]
        assert len(session) == 2
        assert b'"rng"' not in path.read_bytes()


@pytest.mark.parametrize("path", V1_FILES, ids=lambda p: p.name)
def test_v1_files_read_as_v2_events_with_the_v1_draws(path: Path) -> None:
    events = list(read_events(path))
    start, end = events[0], events[-1]
    assert isinstance(start, ev.SessionStart) and isinstance(end, ev.SessionEnd)
    assert start.rng == "dalog.rng.v1"
    assert start.schema_version == 1
    topics = {m.topic for m in read_messages(path)}
    assert "/session" in topics and "/session/start" not in topics


@pytest.mark.parametrize("path", V1_FILES, ids=lambda p: p.name)
def test_v1_files_verify(path: Path) -> None:
    """Re-derived with the v1 draws, every recorded derived event matches."""
    result = verify_file(path)
    assert result.ok, result.mismatch


def test_a_v1_seed_above_two_to_the_53_survives_reading() -> None:
    start = next(iter(read_events(FIXTURES / "v1-patient-stepwise-bigseed.mcap")))
    assert isinstance(start, ev.SessionStart)
    assert start.seed == 2631774302446915820 > ev.MAX_SAFE_INT


def test_replaying_a_big_v1_seed_needs_another_seed(tmp_path: Path) -> None:
    """A v2 file cannot hold the seed: the replay says so and writes nothing; with
    --seed it writes a v2 file that keeps the v1 draws' version and verifies."""
    src = FIXTURES / "v1-patient-stepwise-bigseed.mcap"
    out = tmp_path / "r.mcap"
    with pytest.raises(ParameterError, match=r"above 2\*\*53 - 1.*--seed"):
        replay_file(src, out, overrides={"alpha": "0.2"})
    assert not out.exists()
    replay_file(src, out, overrides={"alpha": "0.2"}, seed=7)
    start = next(iter(read_events(out)))
    assert isinstance(start, ev.SessionStart)
    assert (start.seed, start.rng, start.schema_version) == (7, "dalog.rng.v1", 2)
    assert {m.topic for m in read_messages(out)} >= {"/session/start", "/session/end"}
    assert verify_file(out).ok


def test_replaying_a_small_v1_seed_writes_v2(tmp_path: Path) -> None:
    out = tmp_path / "r.mcap"
    replay_file(FIXTURES / "v1-tightening-stepwise.mcap", out, overrides={"alpha": "0.2"})
    start = next(iter(read_events(out)))
    assert isinstance(start, ev.SessionStart)
    assert start.schema_version == 2 and start.rng == "dalog.rng.v1"
    assert verify_file(out).ok


def test_cli_verifies_v1_files() -> None:
    proc = subprocess.run([sys.executable, "-m", "dalog", "verify", *map(str, V1_FILES)],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count(": OK") == len(V1_FILES)
