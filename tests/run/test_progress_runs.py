"""Progress bars of the many-runs and many-files commands (issue 14.4): drawn on a
terminal, nothing on stderr when it is not one or under --quiet."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pexpect

ENV = {**os.environ, "CI": "1", "COLUMNS": "200"}
DALOG = [sys.executable, "-m", "dalog"]


def on_a_terminal(args: list[str]) -> str:
    """What ``dalog ARGS`` shows on a pseudo-terminal (its exit status checked)."""
    child = pexpect.spawn(DALOG[0], [*DALOG[1:], *args], env=ENV, timeout=300,
                          encoding="utf-8", dimensions=(24, 200))
    child.expect(pexpect.EOF)
    seen = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", child.before or "")  # colours, cursor
    child.close()
    assert child.exitstatus == 0, seen
    return seen


def test_simulate_runs_and_export_show_a_bar_on_a_terminal_only(tmp_path: Path) -> None:
    sim = ["simulate", "--teacher", "patient", "--turns", "15", "--runs", "12", "-j", "1"]
    piped = subprocess.run([*DALOG, *sim, "-o", str(tmp_path / "piped")],
                           capture_output=True, text=True, env=ENV, timeout=300)
    assert piped.returncode == 0, piped.stderr
    assert piped.stderr == ""
    assert "12 sessions" in piped.stdout
    shown = on_a_terminal([*sim, "-o", str(tmp_path / "tty")])
    assert "simulating" in shown and "/12" in shown  # the bar: label, done/total
    quiet = on_a_terminal([*sim, "-o", str(tmp_path / "quiet"), "-q"])
    assert "simulating" not in quiet and "/12" not in quiet
    assert len(list((tmp_path / "quiet").glob("*.mcap"))) == 12

    files = sorted(str(p) for p in (tmp_path / "tty").glob("*.mcap"))
    exp = ["export", *files, "--dataset", str(tmp_path / "d1")]
    shown = on_a_terminal(exp)
    assert "exporting" in shown and "12 recordings added" in shown
    piped = subprocess.run([*DALOG, "export", *files, "--dataset", str(tmp_path / "d2")],
                           capture_output=True, text=True, env=ENV, timeout=300)
    assert piped.returncode == 0 and piped.stderr == "", piped.stderr
