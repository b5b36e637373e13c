"""Shared by every test process: ``--no-skips`` (tests/noskips.py), and the suite starts
from Python's own SIGINT handling.

A runner started in the background by a shell without job control (``pytest &`` in a
script) inherits SIGINT ignored; so would every dalog process a test starts, and the
Ctrl-C the fault tests send would be lost (12 of them failed so). Restoring Python's
default here (in the main process and in every xdist worker) gives the tests the
disposition a terminal gives a user's dalog.

Under ``make mutate`` (docs/TESTING.md) every test starts with dalog's ``functools``
caches empty: mutmut forks each mutant's run from a process that already ran the suite, so
a cached function (the compiled default lexicon, the default world) would answer from the
unmutated code and none of its mutants could be killed.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Iterator

import pytest

from noskips import pytest_addoption, pytest_runtest_makereport

__all__ = ["pytest_addoption", "pytest_runtest_makereport"]  # --no-skips (tests/noskips.py)

if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(autouse=True)
def _cold_caches_under_mutation() -> Iterator[None]:
    if os.environ.get("MUTANT_UNDER_TEST"):
        for name, module in list(sys.modules.items()):
            if name == "dalog" or name.startswith("dalog."):
                for value in list(vars(module).values()):
                    clear = getattr(value, "cache_clear", None)
                    if callable(clear):
                        clear()
    yield
