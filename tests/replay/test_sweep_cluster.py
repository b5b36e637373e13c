"""``--cluster local`` (a Dask LocalCluster): ``dalog sweep`` writes the bytes of ``--jobs 1``,
also when a worker process is SIGKILLed mid-run (its tasks run again elsewhere; tasks
are pure); ``dalog fit`` and ``dalog simulate --runs`` write what ``--jobs 1`` writes."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed", reason="dask.distributed is not installed (the "
                    "optional extra dalog[cluster], also in dalog[dev]): --cluster untested")
pytest.importorskip("dalog.run.cluster", reason="dalog.run.cluster is not on this branch yet")

import psutil
from dask_workers import dask_workers

from dalog.mcap import write_recording
from dalog.replication.simulate import simulate

DALOG = [sys.executable, "-m", "dalog"]
ENV = {**os.environ, "CI": "1", "COLUMNS": "200"}
# 2 files x 10,000 sets: 18 tasks (of at most 1,149 stepwise sets, 3,640 switching):
# more than a 2-worker cluster holds in flight.
GRID = ["--grid", "alpha=0.05:0.3:100", "--grid", "tau=0.08:0.32:100"]


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    d = tmp_path_factory.mktemp("swc")
    out = []
    for i, (persona, learner) in enumerate((("patient", "stepwise"), ("staged", "switching"))):
        path = d / f"s{i}.mcap"
        write_recording(path, simulate(persona, learner, seed=i + 1, turns=60))
        out.append(path)
    return out


def sweep(files: list[Path], out: Path, *opts: str) -> subprocess.Popen[str]:
    return subprocess.Popen([*DALOG, "sweep", *map(str, files), *GRID, "-o", str(out),
                             "--quiet", *opts], env=ENV, stderr=subprocess.PIPE, text=True)


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def serial(files: list[Path], tmp_path_factory: pytest.TempPathFactory) -> str:
    out = tmp_path_factory.mktemp("serial") / "r.parquet"
    proc = sweep(files, out, "--jobs", "1")
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    return digest(out)


def test_sweep_on_a_local_cluster_writes_the_bytes_of_jobs_1(
        files: list[Path], serial: str, tmp_path: Path) -> None:
    out = tmp_path / "r.parquet"
    proc = sweep(files, out, "--cluster", "local")
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    assert digest(out) == serial


def test_a_worker_killed_mid_sweep_changes_no_byte(files: list[Path], serial: str,
                                                   tmp_path: Path) -> None:
    out = tmp_path / "r.parquet"
    proc = sweep(files, out, "--cluster", "local")
    parent = psutil.Process(proc.pid)
    deadline = time.monotonic() + 300
    # Once the first row group is written, the next tasks run or wait on the workers.
    while not any(p.stat().st_size > 4 for p in tmp_path.glob(".r.parquet.*.part")):
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        assert time.monotonic() < deadline
        time.sleep(0.01)
    workers = dask_workers(parent, recursive=True)
    assert workers, "no Dask worker process found"
    os.kill(workers[0].pid, signal.SIGKILL)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    assert proc.poll() is not None and not list(tmp_path.glob(".r.parquet.*"))
    assert digest(out) == serial


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*DALOG, *args], capture_output=True, text=True, env=ENV,
                          timeout=600)


def test_fit_on_a_local_cluster_reports_what_jobs_1_reports(tmp_path: Path) -> None:
    args = ["fit", "-e", "2", "--trials", "3", "--seeds", "4", "--quiet"]
    outs = []
    for opts in (["--jobs", "1"], ["--cluster", "local"]):
        out = tmp_path / f"f{len(outs)}.md"
        proc = run(*args, *opts, "-o", str(out))
        assert proc.returncode == 0, proc.stderr
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]


def test_simulate_runs_on_a_local_cluster_write_what_jobs_1_writes(tmp_path: Path) -> None:
    outs = []
    for opts in (["--jobs", "1"], ["--cluster", "local"]):
        d, t = tmp_path / f"d{len(outs)}", tmp_path / f"t{len(outs)}.csv"
        proc = run("simulate", "--teacher", "S6", "--runs", "3", "-o", str(d), "--quiet", *opts)
        assert proc.returncode == 0, proc.stderr
        proc = run("simulate", "--teacher", "S6", "--runs", "500", "-o", str(t), *opts)
        assert proc.returncode == 0, proc.stderr
        outs.append(([digest(f) for f in sorted(d.glob("*.mcap"))], t.read_bytes()))
    assert outs[0] == outs[1] and len(outs[0][0]) == 3
