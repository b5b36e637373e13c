"""dalog.run.signals: SIGTERM ends a session like Ctrl-C; critical sections hold signals."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest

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
