"""A wait on input ends on SIGTERM even when the signal does not interrupt the wait.

CI once saw ``dalog record`` sit at its object prompt for 30 s after SIGTERM: the signal
was taken by Python's C handler (marked due) without ending the read() the main thread
was blocked in, which happens when it lands just before the read() call or is given by the
kernel to another thread. These tests make the second case happen every time: the child
blocks SIGTERM on its main thread and runs a second thread, so the kernel must hand the
signal to that thread, and the main thread's wait is never interrupted. The controls show
that a plain ``os.read``, ``time.sleep`` or ``Future.result`` then waits on (the premise
of the test); every wait dalog makes on input, a server's idle wait and the wait for a
worker's result must end with the handler's exception instead.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

# The child: SIGTERM raises Terminated (as in every dalog command), a second thread takes
# signals, the main thread blocks SIGTERM, then says "waiting" and waits on its stdin.
_CHILD = """
import concurrent.futures, os, signal, sys, threading, time
from dalog.run import signals
from dalog.record.drivers import jsonl, terminal

how = sys.argv[1]
threading.Thread(target=time.sleep, args=(60,), daemon=True).start()
if how == "terminal-key-tty":
    master, slave = os.openpty()
    stdin = os.fdopen(slave, "r")
else:
    stdin = sys.stdin
with signals.terminate_like_interrupt():
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    print("waiting", flush=True)
    try:
        if how == "os.read":
            os.read(0, 10)
        elif how == "read_ready":
            signals.read_ready(0, 10)
        elif how in ("terminal-key-tty", "terminal-key-pipe"):
            terminal.stdio(stdin=stdin, stdout=open(os.devnull, "w")).read_key("> ")
        elif how == "terminal-line":
            terminal.stdio(stdout=open(os.devnull, "w")).read_line("> ")
        elif how == "jsonl":
            list(jsonl.read_lines(sys.stdin.buffer))
        elif how == "time.sleep":
            time.sleep(3600)
        elif how == "idle":
            signals.idle()
        elif how == "future.result":
            concurrent.futures.Future().result()
        elif how == "result_of":
            signals.result_of(concurrent.futures.Future())
    except signals.Terminated:
        print("terminated", flush=True)
        sys.exit(143)
print("read returned", flush=True)
"""


def _start(how: str) -> subprocess.Popen[str]:
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, how], cwd=ROOT,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    assert proc.stdout.readline() == "waiting\n"
    time.sleep(0.3)  # (the child is in its wait)
    proc.send_signal(signal.SIGTERM)
    return proc


@pytest.mark.parametrize("how", ["os.read", "time.sleep", "future.result"])
def test_control_a_plain_wait_is_not_ended_by_a_sigterm_another_thread_takes(how: str
                                                                            ) -> None:
    proc = _start(how)
    try:
        with pytest.raises(subprocess.TimeoutExpired):
            proc.wait(timeout=1.5)
        assert proc.stdout is not None and proc.poll() is None
    finally:
        proc.kill()
        proc.communicate()


@pytest.mark.parametrize("how", ["read_ready", "terminal-key-tty", "terminal-key-pipe",
                                 "terminal-line", "jsonl", "idle", "result_of"])
def test_every_wait_on_input_ends_on_a_sigterm_another_thread_takes(how: str) -> None:
    """The operator's key (on a terminal and from a pipe), the operator's utterance line,
    the line protocol's stdin, a server's idle wait (``dalog view --serve``) and the wait
    for a worker's result (``--jobs``, ``--cluster``) all end with Terminated, though
    nothing comes (the parent holds the child's stdin open and writes nothing)."""
    proc = _start(how)
    try:
        # (wait, not communicate: that would close the child's stdin, an end of input)
        proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
        out, _ = proc.communicate()
    assert out == "terminated\n"
    assert proc.returncode == 143


def test_read_ready_returns_what_arrives_and_empty_at_end_of_input() -> None:
    r, w = os.pipe()
    try:
        os.write(w, b"ringo da yo\n")
        from dalog.run.signals import read_ready

        assert read_ready(r, 100) == b"ringo da yo\n"
        os.close(w)
        w = -1
        assert read_ready(r, 100) == b""
    finally:
        os.close(r)
        if w >= 0:
            os.close(w)
