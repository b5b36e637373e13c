"""``--no-skips``: a test that skips fails instead (``make test`` and CI pass it).

A fresh clone holds everything the suite needs (the MCAP conformance inputs, the Node
packages' lock, the Python lock), and CI's machine has Node: a test that skips there has
lost something it should have had, and a green run would hide it. A run without the flag
(``pytest`` by hand, on a machine without Node) skips as usual and says why (``-ra``).
An expected failure (``xfail``) is not a skip and is left as it is.
"""

from __future__ import annotations

from collections.abc import Generator
from typing import Any

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--no-skips", action="store_true", default=False,
                     help="fail every test that skips (dalog's CI: nothing may be missing)")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]
                              ) -> Generator[None, Any, None]:
    outcome = yield
    report: pytest.TestReport = outcome.get_result()
    if (report.skipped and not hasattr(report, "wasxfail")
            and item.config.getoption("--no-skips")):
        why = report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr
        report.outcome = "failed"
        report.longrepr = f"skipped, and --no-skips makes a skip a failure: {why}"
