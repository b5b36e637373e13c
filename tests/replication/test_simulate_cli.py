"""`dalog simulate`: bulk recordings that look like live ones, one or many seeds."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from dalog import events as ev
from dalog.mcap import open_recording, read_events
from dalog.replay.files import verify_file

DALOG = [sys.executable, "-m", "dalog"]
ENV = {**os.environ, "CI": "1", "COLUMNS": "200"}


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*DALOG, "simulate", *args], capture_output=True, text=True, env=ENV,
                          timeout=120)


def test_a_simulated_file_is_a_finished_recording_that_verifies(tmp_path: Path) -> None:
    f = tmp_path / "t.mcap"
    proc = _run("--teacher", "tightening", "--learner", "stepwise", "--turns", "40",
                "--seed", "7", "-o", str(f))
    assert proc.returncode == 0, proc.stderr
    rec = open_recording(f)
    events = [m.event for m in rec.messages()]
    assert rec.finished
    start = events[0]
    assert isinstance(start, ev.SessionStart) and start.metadata["teacher"] == "S1"  # alias
    assert start.seed == 7 and start.learner == "stepwise"
    assert sum(isinstance(e, ev.Reward) for e in events) == 40
    assert {e.source for e in events if isinstance(e, ev.Perception)} == {"simulated"}
    assert verify_file(f).ok


def test_the_same_seed_gives_the_same_bytes_and_another_seed_does_not(tmp_path: Path) -> None:
    files = [tmp_path / f"{n}.mcap" for n in "abc"]
    for f, seed in zip(files, ["3", "3", "4"], strict=True):
        assert _run("--teacher", "staged", "--learner", "switching", "--turns", "30",
                    "--seed", seed, "-o", str(f)).returncode == 0
    digest = [hashlib.sha256(f.read_bytes()).hexdigest() for f in files]
    assert digest[0] == digest[1] != digest[2]


def test_runs_write_one_seeded_file_each(tmp_path: Path) -> None:
    d = tmp_path / "sims"
    proc = _run("--teacher", "yes-only", "--runs", "5", "--seed", "10", "-o", str(d))
    assert proc.returncode == 0, proc.stderr
    files = sorted(d.glob("*.mcap"))
    assert len(files) == 5
    seeds = sorted(next(read_events(f)).seed for f in files)  # type: ignore[attr-defined]
    assert seeds == [10, 11, 12, 13, 14]


@pytest.mark.parametrize("args, message", [
    (["--teacher", "nobody"], "unknown persona"),
    (["--set", "tau=-1"], "tau"),
    (["--set", "nosuch=1"], "alpha"),
    (["--teacher-set", "turns=abc"], "turns"),
    (["--teacher-set", "colour=red"], "colour"),
    (["--learner", "deep"], "stepwise"),
    (["--teacher", "P15"], "unknown persona 'P15'"),
    (["--turns", str(10**20)], "--turns must be in [1, 1,000,000]"),
    (["--teacher-set", "turns=1e30"], "$.turns"),
    (["--teacher-set", "counts={}"], "field 'counts' sum to 0"),
    (["--runs", str(10**9), "--turns", "100"], "--runs must be in"),
    (["--runs", "200000", "--turns", "100000"], "session-turns"),
    (["--seed", str(2**53 - 2), "--runs", "5"], "leaves [0, 2**53)"),
    (["--jobs", "0", "--runs", "2"], "--jobs"),
])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path: Path, args: list[str],
                                                  message: str) -> None:
    f = tmp_path / "x.mcap"
    proc = _run(*args, "-o", str(f))
    assert proc.returncode != 0
    assert len(proc.stderr.strip().splitlines()) == 1 and message in proc.stderr, proc.stderr
    assert not f.exists()


def test_simulate_refuses_to_overwrite(tmp_path: Path) -> None:
    f = tmp_path / "x.mcap"
    f.write_bytes(b"mine")
    proc = _run("-o", str(f))
    assert proc.returncode != 0 and "exists" in proc.stderr
    assert f.read_bytes() == b"mine"
    assert _run("-o", str(f), "--force", "--turns", "5").returncode == 0
    assert open_recording(f).finished


def test_runs_into_a_table_use_the_batch_and_equal_the_recordings(tmp_path: Path) -> None:
    """One row per session; its final probabilities are those of the scalar recordings."""
    import polars as pl

    table = tmp_path / "t.parquet"
    proc = _run("--teacher", "P11", "--learner", "switching", "--runs", "4", "--seed", "2",
                "-o", str(table))
    assert proc.returncode == 0, proc.stderr
    df = pl.read_parquet(table)
    assert df["seed"].to_list() == [2, 3, 4, 5] and set(df["persona"]) == {"P11"}
    d = tmp_path / "files"
    assert _run("--teacher", "P11", "--learner", "switching", "--runs", "4", "--seed", "2",
                "-o", str(d)).returncode == 0
    for row, f in zip(df.iter_rows(named=True), sorted(d.glob("*.mcap")), strict=True):
        events = list(read_events(f))
        last = [e for e in events if isinstance(e, ev.QSnapshot) and e.block == "process"][-1]
        assert abs(last.states["ka"]["recall"].p - row["p_process_ka_recall"]) < 1e-12


def test_jobs_do_not_change_a_byte(tmp_path: Path) -> None:
    outs = {}
    for jobs in ("1", "2"):
        d = tmp_path / f"j{jobs}"
        t = tmp_path / f"j{jobs}.csv"
        assert _run("--teacher", "S6", "--runs", "3", "-o", str(d), "--jobs", jobs,
                    "--quiet").returncode == 0
        assert _run("--teacher", "S6", "--runs", "5000", "-o", str(t), "--jobs", jobs
                    ).returncode == 0
        outs[jobs] = ([hashlib.sha256(f.read_bytes()).hexdigest()
                       for f in sorted(d.glob("*.mcap"))], t.read_bytes())
    assert outs["1"] == outs["2"] and len(outs["1"][0]) == 3
