"""dalog.run.cluster: dalog's tasks on a Dask LocalCluster give the single-process result bit for
bit, also when a worker is killed mid-task; an unreachable scheduler is one line."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from dask_workers import dask_workers

from dalog.mcap import write_recording
from dalog.replication.simulate import simulate
from dalog.run.cluster import DaskExecutor, connect
from dalog.tables import dataset as ds

DALOG = [sys.executable, "-m", "dalog"]
ENV = {**os.environ, "CI": "1", "COLUMNS": "200"}


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    # 200 recordings: 7 chunks (tasks), more than a 2-worker cluster holds in flight.
    d = tmp_path_factory.mktemp("cl")
    out = []
    for i in range(200):
        path = d / f"c{i:03d}.mcap"
        write_recording(path, simulate("staged", ("stepwise", "switching")[i % 2], seed=i,
                                       turns=20, participant=f"p{i}"), mode="bulk")
        out.append(path)
    return out


def snapshot(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and p.name != ".lock"}


@pytest.fixture(scope="module")
def serial(files: list[Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    root = tmp_path_factory.mktemp("serial") / "ds"
    proc = subprocess.run([*DALOG, "export", *map(str, files), "--dataset", str(root),
                           "--jobs", "1"], capture_output=True, text=True, env=ENV)
    assert proc.returncode == 0, proc.stderr
    return snapshot(root)


def test_local_cluster_map_yields_in_task_order_on_two_workers(files: list[Path]) -> None:
    ex = connect("local", workers=2)
    try:
        assert isinstance(ex, DaskExecutor) and ex.workers == 2
        work = ds.chunks([ds.source_of(f) for f in files[:70]])
        got = list(ex.map(ds.read_chunk, work))
        pids = set(ex.client.run(os.getpid).values())
    finally:
        ex.close()
    assert got == [ds.read_chunk(c) for c in work]
    assert len(pids) == 2 and os.getpid() not in pids


def test_a_worker_killed_mid_task_has_its_task_run_again(files: list[Path]) -> None:
    work = ds.chunks([ds.source_of(f) for f in files])
    ex = connect("local", workers=2)
    try:
        results = ex.map(ds.read_chunk, work)
        got = [next(results)]
        busy = [w for w, keys in ex.client.processing().items() if keys]
        pid = ex.client.run(os.getpid)[busy[0]]
        os.kill(pid, signal.SIGKILL)  # a worker with a task running or queued
        got += list(results)
    finally:
        ex.close()
    assert len(work) == 7 and got == [ds.read_chunk(c) for c in work]


def test_export_on_a_local_cluster_writes_the_dataset_of_jobs_1(
        files: list[Path], serial: dict[str, str], tmp_path: Path) -> None:
    root = tmp_path / "ds"
    proc = subprocess.run([*DALOG, "export", *map(str, files), "--dataset", str(root),
                           "--cluster", "local"], capture_output=True, text=True, env=ENV)
    assert proc.returncode == 0, proc.stderr
    assert snapshot(root) == serial


def test_a_worker_killed_mid_export_changes_nothing(files: list[Path], serial: dict[str, str],
                                                   tmp_path: Path) -> None:
    root = tmp_path / "ds"
    proc = subprocess.Popen([*DALOG, "export", *map(str, files), "--dataset", str(root),
                             "--cluster", "local"], env=ENV, stderr=subprocess.PIPE, text=True)
    parent = psutil.Process(proc.pid)
    deadline = time.monotonic() + 120
    # Once the first chunk is written the others are running or queued on the workers.
    while not list(root.glob(".incoming-*/sessions/*.parquet")):
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        assert time.monotonic() < deadline
        time.sleep(0.01)
    workers = dask_workers(parent)
    assert len(workers) == 2
    os.kill(workers[0].pid, signal.SIGKILL)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert not psutil.pid_exists(workers[0].pid) or \
        psutil.Process(workers[0].pid).status() == psutil.STATUS_ZOMBIE
    assert snapshot(root) == serial


def test_an_unreachable_scheduler_is_one_line(files: list[Path], tmp_path: Path) -> None:
    root = tmp_path / "ds"
    t0 = time.monotonic()
    proc = subprocess.run([*DALOG, "export", str(files[0]), "--dataset", str(root),
                           "--cluster", "tcp://127.0.0.1:9"], capture_output=True, text=True,
                          env=ENV)
    assert time.monotonic() - t0 < 30
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot reach a Dask scheduler at 'tcp://127.0.0.1:9'" in lines[0]
    assert not root.exists()
    proc = subprocess.run([*DALOG, "export", str(files[0]), "--dataset", str(root),
                           "--cluster", "local", "--jobs", "2"], capture_output=True,
                          text=True, env=ENV)
    assert proc.stderr.strip() == "dalog: error: --jobs and --cluster exclude each other"
