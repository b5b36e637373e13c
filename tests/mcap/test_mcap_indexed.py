"""A live recording, once closed, is an ordinary indexed MCAP file: mcap's indexed reader
(``make_reader``: summary, chunk indexes, message indexes) and ``rerun mcap convert`` see
every message, in the chunk written for its group. (@mcap/core in Node:
tests/mcap/test_node_mcap.py.)"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

from dalog.events import codec
from dalog.mcap import RecordingWriter, read_messages

from mcap_live_writer import groups

RERUN = shutil.which("rerun") or (
    str(Path(sys.executable).with_name("rerun"))
    if Path(sys.executable).with_name("rerun").exists() else None)


def _live(path: Path, n_groups: int = 60) -> list[list[tuple[object, int]]]:
    session = groups(13, 30)[:n_groups]
    with RecordingWriter(path, mode="durable") as writer:
        for group in session:
            writer.write_group(group)
    return session  # type: ignore[return-value]


def test_make_reader_sees_every_message_one_chunk_per_group(tmp_path: Path) -> None:
    path = tmp_path / "live.mcap"
    session = _live(path)
    expected = [(codec.encode(e), t) for g in session for e, t in g]  # type: ignore[arg-type]
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == len(expected)
        assert len(summary.chunk_indexes) == len(session)  # a chunk per group
        got = [(m.data, m.log_time) for _, _, m in reader.iter_messages(log_time_order=False)]
    assert got == expected
    assert [(codec.encode(m.event), m.log_time_ns) for m in read_messages(path)] == expected


@pytest.mark.skipif(RERUN is None, reason="rerun binary not installed: rerun mcap not run")
def test_rerun_mcap_convert_sees_every_message(tmp_path: Path) -> None:
    from rerun.chunk import RrdReader

    path = tmp_path / "live.mcap"
    session = _live(path)
    assert RERUN is not None
    rrd = tmp_path / "live.rrd"
    proc = subprocess.run([RERUN, "mcap", "convert", str(path), "-o", str(rrd)],
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "CI": "1"})
    assert proc.returncode == 0, proc.stderr
    summary = str(RrdReader(str(rrd)).store().summary())
    rows = sum(int(m.group(1)) for line in summary.splitlines() if "McapMessage:data" in line
               for m in [re.search(r"rows=(\d+)", line)] if m)
    assert rows == sum(len(g) for g in session)
    check = subprocess.run([RERUN, "mcap", "check", str(path)], capture_output=True,
                           text=True, timeout=120, env={**os.environ, "CI": "1"})
    assert check.returncode == 0, check.stdout + check.stderr


def test_indexed_message_count_is_mcaps_and_refuses_an_unfinished_file(tmp_path: Path) -> None:
    """What `make demo` prints: mcap's indexed reader's count; a crashed live file (no
    summary yet) is a one-line error, not 0."""
    from dalog.errors import FileFormatError
    from dalog.mcap import indexed_message_count

    path = tmp_path / "live.mcap"
    session = _live(path, 20)
    assert indexed_message_count(path) == sum(len(g) for g in session)
    crashed = tmp_path / "crashed.mcap"
    crashed.write_bytes(path.read_bytes()[:-200])
    with pytest.raises(FileFormatError, match=r"crashed\.mcap"):
        indexed_message_count(crashed)
