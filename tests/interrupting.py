"""Test helpers for Ctrl-C in the middle of writing (shared by the writer tests)."""

from __future__ import annotations

import io
import signal
from collections.abc import Iterator
from typing import Any

import pytest


class InterruptingStream(io.BytesIO):
    """A target whose n-th write receives a SIGINT (or ``signum``) in the middle of the
    writer's work."""

    def __init__(self, at_write: int) -> None:
        super().__init__()
        self.writes = 0
        self.at_write = at_write
        self.signum = signal.SIGINT

    def write(self, data: Any) -> int:
        self.writes += 1
        if self.writes == self.at_write:
            signal.raise_signal(self.signum)  # the handler runs right here, mid-write
        return super().write(data)


@pytest.fixture
def default_sigint() -> Iterator[None]:
    """Python's own SIGINT handler (KeyboardInterrupt) for the duration of a test."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
