"""info, verify, table and export over many files: the same output on one core or on every
core (--jobs), workers' warnings as the parent's own, a progress bar only on a terminal."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pexpect
import pytest

from dalog.mcap import write_recording
from dalog.replication.simulate import simulate

DALOG = [sys.executable, "-m", "dalog"]
ENV = {**os.environ, "CI": "1", "COLUMNS": "200"}


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    d = tmp_path_factory.mktemp("jobs")
    out = []
    for i in range(8):
        path = d / f"r{i}.mcap"
        write_recording(path, simulate("tightening", ("stepwise", "switching")[i % 2],
                                       seed=i, turns=25, participant=f"p{i}"), mode="bulk")
        out.append(path)
    # An unfinished file (cut): its warning comes from whichever process reads it.
    data = out[3].read_bytes()
    cut = d / "r3-cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    return [*out, cut]


def dalog_cli(*args: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*DALOG, *map(str, args)], capture_output=True, text=True, env=ENV)


@pytest.mark.parametrize("command", [["info"], ["verify"],
                                     ["table", "utterances", "-f", "csv"],
                                     ["table", "stages", "-f", "markdown"]])
def test_one_core_and_every_core_print_the_same(files: list[Path], command: list[str]
                                                ) -> None:
    # verify and info run one task per file, table one per chunk of files.
    got = [dalog_cli(*command, *files, "--jobs", jobs) for jobs in ("1", "2")]
    assert got[0].returncode == got[1].returncode
    assert got[0].stdout == got[1].stdout and got[0].stdout
    assert got[0].stderr == got[1].stderr
    assert got[0].stderr.count("dalog: warning:") == 1 and "r3-cut.mcap" in got[0].stderr


def test_verify_prints_each_file_in_order_then_a_summary(files: list[Path]) -> None:
    proc = dalog_cli("verify", *files, "--jobs", "2")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert [line.split(":")[0] for line in lines[:-1]] == [str(f) for f in files]
    assert lines[-1] == f"9 files in {files[0].parent}/: all 9 OK"


def test_a_progress_bar_is_drawn_on_a_terminal_only(files: list[Path]) -> None:
    args = ["-m", "dalog", "verify", *map(str, files), "--jobs", "1"]
    env = {**ENV, "TERM": "xterm"}
    shown, quiet = (re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", pexpect.run(
        sys.executable, args=a, env=env, timeout=120).decode())
                    for a in (args, [*args, "--quiet"]))
    label = f"verifying 9 files in {files[0].parent}/"
    assert label in shown and label not in quiet
    assert "all 9 OK" in shown and "all 9 OK" in quiet
    piped = dalog_cli("verify", *files)  # stderr is not a terminal here
    assert label not in piped.stderr


def test_bad_jobs_are_one_line(files: list[Path]) -> None:
    proc = dalog_cli("info", files[0], "--jobs", "0")
    assert proc.returncode != 0
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith("dalog: error:") and "--jobs" in line and "1" in line
