"""issue 23, I and the minor faults, through real subprocesses: a port in use is one line
before any file is made; a repeated key in a protocol line is an error line; option
conflicts are refused; a figure's unknown suffix is refused."""

from __future__ import annotations

import json
import socket
import subprocess
from pathlib import Path

import pytest

from read_commands import DALOG, run

REC = Path(__file__).resolve().parent.parent / "recordings" / "tightening-stepwise.mcap"


@pytest.fixture
def busy_port() -> int:
    """A port something else listens on (for the test's life)."""
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen()
    yield sock.getsockname()[1]  # type: ignore[misc]
    sock.close()


def test_record_serve_on_a_port_in_use_is_one_line_and_makes_no_file(
        busy_port: int, tmp_path: Path) -> None:
    """I: it said it served the live view and streamed into the other process's server."""
    out = tmp_path / "s.mcap"
    proc = subprocess.run([*DALOG, "record", "--jsonl", "--serve", "--serve-port",
                           str(busy_port), "-o", str(out), "-p", "P"], input="",
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"dalog: error: port {busy_port} on 127.0.0.1 is in use by another program "
        "(another dalog view or rerun?): stop it, or give another port"]
    assert not out.exists()


def test_study_on_a_port_in_use_is_one_line_and_makes_no_file(
        busy_port: int, tmp_path: Path) -> None:
    out = tmp_path / "s.mcap"
    proc = subprocess.run([*DALOG, "study", "-o", str(out), "-p", "P", "--port",
                           str(busy_port)], capture_output=True, text=True, timeout=60)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode != 0 and len(lines) == 1 and "Address already in use" in lines[0]
    assert not out.exists()


def test_a_repeated_key_in_a_protocol_line_is_an_error_line(tmp_path: Path) -> None:
    """The last one silently won."""
    lines = ['{"type": "perception", "object": "apple", "object": "banana"}',
             '{"type": "perception", "object": "apple"}']
    proc = subprocess.run([*DALOG, "record", "--jsonl", "-o", str(tmp_path / "d.mcap"),
                           "-p", "D"], input="\n".join(lines) + "\n", capture_output=True,
                          text=True, timeout=60)
    replies = [json.loads(x) for x in proc.stdout.splitlines()]
    errors = [r for r in replies if r["type"] == "error"]
    assert [e["line"] for e in errors] == [1] and "'object' appears twice" in errors[0]["message"]


def test_turns_given_twice_is_refused(tmp_path: Path) -> None:
    """--teacher-set turns=-1 was ignored when --turns was given too."""
    proc = run(["simulate", "--teacher", "S1", "--turns", "5", "--teacher-set", "turns=-1",
                "-o", str(tmp_path / "x.mcap")])
    assert proc.returncode == 2 and "give one" in proc.stderr
    assert not (tmp_path / "x.mcap").exists()


def test_a_figure_with_an_unknown_suffix_is_refused(tmp_path: Path) -> None:
    """figure -o f.bmp wrote f.bmp.png, f.bmp.svg and f.bmp.pdf."""
    proc = run(["figure", "fig3", str(REC), "-o", str(tmp_path / "f.bmp")])
    assert proc.returncode == 2 and "png, svg, pdf" in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_worker_killed_mid_sweep_ends_the_command_in_one_line(tmp_path: Path) -> None:
    """K: nothing in a sweep waits without bound (its waits end when its tasks do, or when
    the pool breaks); a worker killed mid-task was BrokenProcessPool's traceback."""
    import time

    import psutil

    out = tmp_path / "k.parquet"
    proc = subprocess.Popen([*DALOG, "sweep", str(REC), "--grid", "alpha=0.01:0.5:2000",
                             "--grid", "tau=0.05:0.5:100", "-o", str(out), "-q", "-j", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    me = psutil.Process(proc.pid)
    deadline = time.monotonic() + 60
    workers: list[psutil.Process] = []
    while time.monotonic() < deadline and not workers:
        workers = [c for c in me.children(recursive=True) if c.parent() and
                   c.parent().pid != proc.pid and c.cpu_times().user > 0.2]
        time.sleep(0.1)
    assert workers, "no worker started"
    workers[0].kill()
    _, err = proc.communicate(timeout=120)
    lines = err.strip().splitlines()
    assert proc.returncode != 0 and "Traceback" not in err, err
    assert len(lines) == 1 and "a worker process ended abruptly" in lines[0], err
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == []
