"""dalog.run.signals: SIGTERM ends a session like Ctrl-C; critical sections hold signals."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from typing import Any

import pytest

from dalog.run import signals
from dalog.run.signals import Terminated, deferred, in_critical_section, terminate_like_interrupt


def test_sigint_inside_a_critical_section_is_raised_when_it_ends() -> None:
    done = []
    with pytest.raises(KeyboardInterrupt), deferred():
        os.kill(os.getpid(), signal.SIGINT)
        done.append("after the signal")  # the unit is completed first
        assert in_critical_section()
    assert done == ["after the signal"]
    assert not in_critical_section()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_sections_nest_and_only_the_outermost_raises() -> None:
    seen = []
    with pytest.raises(Terminated), terminate_like_interrupt(), deferred():
        with deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            seen.append("inner done")
        seen.append("outer done")
    assert seen == ["inner done", "outer done"]


def test_sigterm_is_a_keyboard_interrupt_under_terminate_like_interrupt() -> None:
    with pytest.raises(KeyboardInterrupt) as info, terminate_like_interrupt():
        os.kill(os.getpid(), signal.SIGTERM)
    assert isinstance(info.value, Terminated)
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


def test_a_foreign_handler_is_left_alone() -> None:
    got = []

    def mine(signum: int, frame: object) -> None:
        got.append(signum)

    old = signal.signal(signal.SIGINT, mine)
    try:
        with deferred():
            os.kill(os.getpid(), signal.SIGINT)
        assert got == [signal.SIGINT]
    finally:
        signal.signal(signal.SIGINT, old)


def test_default_sigterm_held_in_a_section_still_ends_the_process() -> None:
    """Without terminate_like_interrupt the held SIGTERM keeps its default action (exit)
    but only after the section wrote its unit."""
    code = textwrap.dedent("""
        import os, signal, sys
        from dalog.run.signals import deferred
        with deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            sys.stdout.write("unit complete\\n"); sys.stdout.flush()
        sys.stdout.write("not reached\\n")
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=30, check=False)
    assert proc.stdout == "unit complete\n"
    assert proc.returncode == -signal.SIGTERM


class _NoTimeoutFuture:
    """A future whose ``result(timeout=...)`` fails as Dask's can (distributed 2026.11:
    ``UnboundLocalError`` when the task ends as the timeout runs out); done from another
    thread after a while."""

    def __init__(self, value: object, after_s: float) -> None:
        import threading

        self._callbacks: list[Any] = []
        self._done = False
        self._value = value
        self._timer = threading.Timer(after_s, self._finish)
        self._timer.start()

    def _finish(self) -> None:
        self._done = True
        for fn in self._callbacks:
            fn(self)

    def add_done_callback(self, fn: Any) -> None:
        if self._done:
            fn(self)
        else:
            self._callbacks.append(fn)

    def result(self, timeout: float | None = None) -> object:
        if timeout is not None:
            raise UnboundLocalError("cannot access local variable 'result'")
        assert self._done, "result() asked before the future was done"
        return self._value


def test_result_of_waits_for_done_and_never_asks_for_a_result_with_a_timeout() -> None:
    """signals.result_of waits on the future's done callback, 200 ms at a time, then asks
    for the result of a done future: Dask's result(timeout=...) race cannot reach it, and a
    task longer than one poll is still waited for (here three polls)."""
    future = _NoTimeoutFuture("value", after_s=3 * signals.POLL_MS / 1000)
    assert signals.result_of(future) == "value"
    assert signals.result_of(_NoTimeoutFuture(7, after_s=0.0)) == 7
