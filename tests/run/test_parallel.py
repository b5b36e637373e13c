"""dalog.run.parallel: every executor gives the same results in task order; dalog.run.progress."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from dalog.errors import ParameterError
from dalog.run.parallel import Processes, Serial, available_cores, make_executor, run_all
from dalog.run.progress import describe_files, progress


def _square_with_pid(x: int) -> tuple[int, int]:
    # later tasks finish first, so an executor that yields in completion order fails
    import time

    time.sleep(0.002 * (10 - x % 10))
    return x * x, os.getpid()


def test_process_pool_yields_in_task_order_and_uses_several_processes() -> None:
    ex = make_executor(jobs=2)
    assert isinstance(ex, Processes) and ex.workers == 2
    try:
        got = list(ex.map(_square_with_pid, range(40)))
    finally:
        ex.close()
    assert [v for v, _ in got] == [x * x for x in range(40)]
    assert len({pid for _, pid in got}) >= 2 and os.getpid() not in {pid for _, pid in got}


def test_serial_and_pool_agree() -> None:
    serial = run_all(_square_with_pid, range(25), jobs=1)
    pooled = run_all(_square_with_pid, range(25), jobs=2)
    assert [v for v, _ in serial] == [v for v, _ in pooled]
    assert {pid for _, pid in serial} == {os.getpid()}


def test_jobs_default_to_the_available_cores() -> None:
    ex = make_executor()
    expected = available_cores()
    assert ex.workers == expected
    assert isinstance(ex, Serial) == (expected == 1)
    ex.close()


@pytest.mark.parametrize("bad", [0, -3])
def test_bad_jobs_are_one_line_errors(bad: int) -> None:
    with pytest.raises(ParameterError, match="--jobs must be"):
        make_executor(jobs=bad)


def test_jobs_and_cluster_exclude_each_other() -> None:
    with pytest.raises(ParameterError, match="exclude"):
        make_executor(jobs=2, cluster="local")


def test_file_lists_are_summarised() -> None:
    assert describe_files(["a.mcap", "b.mcap"]) == "a.mcap, b.mcap"
    many = [Path("sims") / f"s{i}.mcap" for i in range(1000)]
    assert describe_files(many) == "1,000 files in sims/"
    mixed = [*many[:5], Path("other/x.mcap")]
    assert describe_files(mixed) == "6 files in 2 folders"


def test_progress_is_silent_when_stderr_is_not_a_terminal(capsys: pytest.CaptureFixture[str]
                                                          ) -> None:
    with progress(10, "reading") as advance:
        for _ in range(10):
            advance(1)
    assert capsys.readouterr().err == ""


def test_workers_are_replaced_after_max_tasks_per_child() -> None:
    ex = make_executor(jobs=1, max_tasks_per_child=3)
    assert isinstance(ex, Processes)
    try:
        pids = [pid for _, pid in ex.map(_square_with_pid, range(9))]
    finally:
        ex.close()
    assert os.getpid() not in pids
    assert len(set(pids)) == 3  # three tasks per process, then a fresh one


def test_an_isolated_single_task_runs_in_a_worker_unless_jobs_1_was_asked(
        tmp_path: Path) -> None:
    """executor_for(isolate=True): a lone task (reading a long recording) runs in a
    worker process, whose memory goes back to the system when it ends; --jobs 1 still
    means this process; small inputs are not isolated (tasks.isolate_reading)."""
    from dalog.tables import tasks

    with tasks.executor_for(1, None, isolate=True) as ex:
        pids = {pid for _, pid in ex.map(_square_with_pid, range(3))}
    assert isinstance(ex, Processes) and os.getpid() not in pids
    with tasks.executor_for(1, 1, isolate=True) as ex:
        assert isinstance(ex, Serial)
    with tasks.executor_for(1, None) as ex:
        assert isinstance(ex, Serial)
    small, large = tmp_path / "small", tmp_path / "large"
    small.write_bytes(b"x" * 10)
    with large.open("wb") as f:
        f.truncate(tasks.ISOLATE_BYTES)  # sparse: its size is what counts
    assert not tasks.isolate_reading([small])
    assert tasks.isolate_reading([small, large])
    assert not tasks.isolate_reading([tmp_path / "missing"])


_INTERRUPTED_POOL = """
import os, sys, time
from pathlib import Path
from dalog.tables import tasks

def forever(path):
    Path(path).write_text(str(os.getpid()))
    while True:
        time.sleep(1)

if __name__ == "__main__":
    note = Path(sys.argv[1])
    try:
        with tasks.executor_for(1, None, isolate=True) as ex:
            ex._get().submit(forever, str(note))
            while not note.exists():
                time.sleep(0.01)
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        print("interrupted")
"""


def test_an_interrupted_pool_ends_its_workers_instead_of_waiting_for_them(
        tmp_path: Path) -> None:
    """Ctrl-C (or SIGTERM) in a command whose worker is reading a long recording: the
    worker is ended at once (Processes.abort), not waited for (waiting held the
    interrupt as long as the task ran: here a task that never ends, so a pool that waits
    never lets the program go on, and the run below times out)."""
    import subprocess
    import sys

    script = tmp_path / "interrupted_pool.py"
    script.write_text(_INTERRUPTED_POOL)
    note = tmp_path / "pid"
    proc = subprocess.run([sys.executable, str(script), str(note)], capture_output=True,
                          text=True, timeout=60)
    assert proc.stdout == "interrupted\n", proc.stderr
    with pytest.raises(ProcessLookupError):
        os.kill(int(note.read_text()), 0)
