"""The dalog CLI as a user meets it: help with examples, info, recover, one-line errors."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from dalog.cli import app
from dalog.mcap import open_recording, read_events

from sessions import record_session

DALOG = [sys.executable, "-m", "dalog"]
ENV = {**os.environ, "CI": "1", "COLUMNS": "200"}


def _dalog(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*DALOG, *args], capture_output=True, text=True, env=ENV, timeout=120)


@pytest.fixture(scope="module")
def rec(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record_session(tmp_path_factory.mktemp("cli") / "s.mcap", turns=50, seed=4)


def _command_names() -> list[str]:
    import typer.main

    group = typer.main.get_command(app)
    return sorted(group.commands)  # type: ignore[attr-defined]


def test_every_command_has_help_with_an_example() -> None:
    names = _command_names()
    assert {"info", "export", "schemas", "recover", "record", "simulate", "replay", "verify",
            "diff", "view"} <= set(names)
    for name in names:
        proc = _dalog(name, "--help")
        assert proc.returncode == 0, name
        assert "Example" in proc.stdout, f"dalog {name} --help has no example"


def test_info_reports_learner_turns_counts_splits_and_final_probabilities(rec: Path) -> None:
    proc = _dalog("info", str(rec))
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    for text in ("T4", "stepwise", "alpha=0.1", "turns", "50", "finished", "reward 50",
                 "final selection probabilities", "motion"):
        assert text in out, text
    splits = [e for e in read_events(rec) if type(e).__name__ == "StateSplit"]
    assert ("no state splits" in out) == (not splits)


@pytest.mark.filterwarnings("ignore::dalog.mcap.UnfinishedRecordingWarning")
def test_info_and_recover_on_an_unfinished_file(rec: Path, tmp_path: Path) -> None:
    cut = tmp_path / "cut.mcap"
    data = rec.read_bytes()
    cut.write_bytes(data[: len(data) // 2 + 7])
    proc = _dalog("info", str(cut))
    assert proc.returncode == 0
    assert "UNFINISHED" in proc.stdout
    assert proc.stderr.count("dalog: warning:") == 1 and "trailing bytes" in proc.stderr
    fixed = tmp_path / "fixed.mcap"
    proc = _dalog("recover", str(cut), "-o", str(fixed))
    assert proc.returncode == 0, proc.stderr
    assert open_recording(fixed).finished
    assert len(list(read_events(fixed))) == len(list(read_events(cut)))
    # never over its input, never over an existing file without --force
    before = cut.read_bytes()
    assert _dalog("recover", str(cut), "-o", str(cut), "--force").returncode != 0
    assert cut.read_bytes() == before
    assert _dalog("recover", str(cut), "-o", str(fixed)).returncode != 0


@pytest.mark.parametrize("content", [b"", os.urandom(300), b"\x89MCAP0\r\n" + b"\x00" * 20])
@pytest.mark.parametrize("command", ["info", "verify", "view --save {out}", "export -o {out}",
                                     "recover -o {out}", "replay -o {out}"])
def test_bad_files_give_one_line_naming_the_file_and_write_nothing(
        tmp_path: Path, content: bytes, command: str) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(content)
    out = tmp_path / "out"
    name, *rest = command.format(out=out).split()
    proc = _dalog(name, str(bad), *rest)
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("dalog: error:") and "bad.mcap" in lines[0]
    assert not out.exists()
    assert bad.read_bytes() == content


def test_a_missing_file_is_one_line(tmp_path: Path) -> None:
    proc = _dalog("info", str(tmp_path / "nope.mcap"))
    assert proc.returncode != 0
    assert len(proc.stderr.strip().splitlines()) == 1 and "nope.mcap" in proc.stderr
