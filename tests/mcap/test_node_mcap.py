"""What Foxglove sees: @mcap/core's indexed reader (Node) reads every message of every
recording in recordings/, of a freshly closed live recording and of a recovered one; its
count equals `dalog info`'s.

The test installs tests/node/package.json (pinned by its package-lock.json) with `npm ci`
into tests/node/node_modules (ignored by git) when it is missing or stale
(tests/node_packages.py); it skips, saying so, only when `node` or `npm` is not installed,
and fails so under `--no-skips` (make test, CI).
"""

from __future__ import annotations

import json
import subprocess
import warnings
from pathlib import Path

import pytest

from dalog.mcap import RecordingWriter, UnfinishedRecordingWarning, recover
from dalog.present.info import summarize_file

from mcap_live_writer import groups
from node_packages import NODE, NODE_DIR, installed, needs_node

RECORDINGS = sorted((Path(__file__).parents[2] / "recordings").glob("*.mcap"))

pytestmark = needs_node


@pytest.fixture(scope="module")
def node_modules() -> Path:
    """tests/node's packages, installed with npm ci when missing or older than the lock."""
    return installed() / "node_modules"


def _indexed_counts(node_modules: Path, files: list[Path]) -> dict[str, int]:
    assert NODE is not None
    proc = subprocess.run([NODE, str(NODE_DIR / "count_messages.js"), *map(str, files)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    counts: dict[str, int] = json.loads(proc.stdout)
    return counts


def _info_count(path: Path) -> int:
    return sum(summarize_file(path).counts.values())


def test_mcap_core_reads_every_message_of_every_recording(
        node_modules: Path, tmp_path: Path) -> None:
    """Indexed (summary + chunk and message indexes, as Foxglove reads a file): the same
    number of messages as dalog info, for the committed recordings, a live recording
    closed cleanly, and a crashed live recording after `dalog recover`."""
    live = tmp_path / "live.mcap"
    session = groups(11, 40)
    with RecordingWriter(live, mode="durable") as writer:
        for group in session:
            writer.write_group(group)
    crashed = tmp_path / "crashed.mcap"
    with RecordingWriter(crashed, mode="durable") as writer:
        for group in session[:50]:
            writer.write_group(group)
        data = crashed.read_bytes()  # a copy taken while it was still being written
    crashed.write_bytes(data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnfinishedRecordingWarning)
        recover(crashed, tmp_path / "recovered.mcap")
    files = [*RECORDINGS, live, tmp_path / "recovered.mcap"]
    assert len(RECORDINGS) >= 10
    counts = _indexed_counts(node_modules, files)
    expected = {str(f): _info_count(f) for f in files}
    assert counts == expected
    assert counts[str(live)] == sum(len(g) for g in session)
    assert counts[str(tmp_path / "recovered.mcap")] == sum(len(g) for g in session[:50])


def test_an_unfinished_live_file_has_no_index_until_recovered(
        node_modules: Path, tmp_path: Path) -> None:
    """The indexed reader needs the summary a clean close (or recover) writes: it refuses
    a crashed file rather than reading a part of it (dalog reads it, and recovers it)."""
    crashed = tmp_path / "crashed.mcap"
    with RecordingWriter(crashed, mode="durable") as writer:
        for group in groups(11, 5):
            writer.write_group(group)
        data = crashed.read_bytes()
    crashed.write_bytes(data)
    assert NODE is not None
    proc = subprocess.run([NODE, str(NODE_DIR / "count_messages.js"), str(crashed)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
