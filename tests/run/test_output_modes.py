"""Outputs get the permissions the user's umask gives a new file, like any other tool's.

Protects: every writer that renames a temporary file into place creates it through
:func:`dalog.run.fsio.temporary` (0666 minus the umask), not ``tempfile.mkstemp`` (0600,
which left figures, sweep tables, simulation tables and .rrd files unreadable to the rest
of a lab's group).
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
REC = ROOT / "recordings" / "tightening-stepwise.mcap"
ENV = {**os.environ, "CI": "1"}


def _dalog(*args: str, cwd: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "dalog", *args], cwd=cwd, env=ENV,
                          capture_output=True, text=True, timeout=300,
                          preexec_fn=lambda: os.umask(0o022))
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize(("args", "made"), [
    (("simulate", "--teacher", "S2", "--seed", "1", "-o", "one.mcap"), "one.mcap"),
    (("simulate", "--teacher", "S2", "--runs", "4", "-o", "runs.parquet"), "runs.parquet"),
    (("sweep", str(REC), "--grid", "alpha=0.1,0.2", "-o", "sweep.parquet"), "sweep.parquet"),
    (("figure", "curves", str(REC), "-o", "fig.png"), "fig.png"),
    (("table", "utterances", str(REC), "-f", "csv", "-o", "t1.csv"), "t1.csv"),
], ids=["simulate", "simulate-runs", "sweep", "figure", "table"])
def test_an_output_has_the_umasks_permissions(tmp_path: Path, args: tuple[str, ...],
                                             made: str) -> None:
    _dalog(*args, cwd=tmp_path)
    assert stat.S_IMODE((tmp_path / made).stat().st_mode) == 0o644


def test_sha256_of_is_the_digest_of_every_byte_of_the_file(tmp_path: Path) -> None:
    """A replay's and a dataset's source hash covers the whole file, past any block."""
    import hashlib

    from dalog.run.fsio import sha256_of

    data = os.urandom(3 * (1 << 20) + 17)
    f = tmp_path / "x.mcap"
    f.write_bytes(data)
    assert sha256_of(f) == sha256_of(str(f)) == hashlib.sha256(data).hexdigest()
    f.write_bytes(data[:-1] + bytes([data[-1] ^ 1]))  # the last byte only
    assert sha256_of(f) != hashlib.sha256(data).hexdigest()
