"""Shared by every test process: ``--no-skips`` (tests/noskips.py), and the suite starts
from Python's own SIGINT handling.

A runner started in the background by a shell without job control (``pytest &`` in a
script) inherits SIGINT ignored; so would every dalog process a test starts, and the
Ctrl-C the fault tests send would be lost (12 of them failed so). Restoring Python's
default here (in the main process and in every xdist worker) gives the tests the
disposition a terminal gives a user's dalog.
"""

from __future__ import annotations

import signal

from noskips import pytest_addoption, pytest_runtest_makereport

__all__ = ["pytest_addoption", "pytest_runtest_makereport"]  # --no-skips (tests/noskips.py)

if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
