"""The signals that end a dalog process, and critical sections they cannot cut.

* :class:`Terminated` is what SIGTERM raises once :func:`terminate_like_interrupt` is in
  force: a subclass of :class:`KeyboardInterrupt`, so every ``except KeyboardInterrupt``
  that closes a session cleanly on Ctrl-C closes it the same way on SIGTERM (``kill``,
  systemd, a container stop).
* :func:`deferred` is a critical section: a SIGINT or SIGTERM that arrives inside it is
  held and raised when the outermost section ends. A writer puts "a reward and the events
  derived from it" or "one record" inside one, so a signal never leaves half of a unit in
  a file. Sections nest; outside the main thread (where Python delivers no signals) they
  cost nothing.
* :func:`read_ready` is ``os.read`` that a SIGINT or SIGTERM always ends, for every wait
  on input (the operator's keys, the line protocol's stdin); :func:`idle` is a server's
  wait for one, :func:`result_of` the wait for a worker's result.

Only the main thread installs handlers; a handler that is not Python's default (a test
harness, an embedding program) is left alone by :func:`deferred` when it is not one of
ours or the default.
"""

from __future__ import annotations

import _signal  # type: ignore[import-not-found]  # the C module under signal
import io
import os
import select
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any, ClassVar, Final, Protocol, TypeVar

SIGNALS: Final = (signal.SIGINT, signal.SIGTERM)
T_co = TypeVar("T_co", covariant=True)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that the same clean-up runs."""


class _Raised:
    signum: ClassVar[int | None] = None


def raised() -> int | None:
    """The signal that dalog's handlers last turned into an exception (None: none since
    :func:`forget_raised`); the CLI's exit status tells SIGINT from SIGTERM by it."""
    return _Raised.signum


def forget_raised() -> None:
    """Start :func:`raised` afresh."""
    _Raised.signum = None


def _raise_for(signum: int) -> None:
    _Raised.signum = signum
    if signum == signal.SIGTERM:
        raise Terminated(f"terminated by signal {signum}")
    raise KeyboardInterrupt


def _on_terminate(signum: int, frame: FrameType | None) -> None:
    _raise_for(signum)


@contextmanager
def terminate_like_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _on_terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def deferrable_interrupts() -> Iterator[None]:
    """Within the block, Python's default SIGINT handler is replaced by dalog's own (which
    raises KeyboardInterrupt the same way), so that every :func:`deferred` section holds
    a Ctrl-C even where another component would otherwise install its own handler over the
    default one (main thread only; a handler that is not the default is kept)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGINT)
    replaced = previous is signal.default_int_handler
    if replaced:
        signal.signal(signal.SIGINT, _on_terminate)
    try:
        yield
    finally:
        if replaced and signal.getsignal(signal.SIGINT) is _on_terminate:
            signal.signal(signal.SIGINT, previous)


# The C functions under signal.getsignal/signal.signal: the same effect without the
# conversions to enums, which cost ~10 us a call (a writer enters a section per group).
# Handlers come back as the C module gives them (SIG_DFL as 0, compared with ==).
_getsignal: Final[Callable[[int], Any]] = _signal.getsignal
_setsignal: Final[Callable[[int, Any], Any]] = _signal.signal


class _State:
    depth: ClassVar[int] = 0
    pending: ClassVar[int | None] = None
    saved: ClassVar[dict[int, Any]] = {}


def _hold(signum: int, frame: FrameType | None) -> None:
    if _State.pending is None:
        _State.pending = int(signum)


def _ours_or_default(handler: Any) -> bool:
    return handler in (signal.default_int_handler, _on_terminate, signal.SIG_DFL)


@contextmanager
def deferred() -> Iterator[None]:
    """A critical section: SIGINT/SIGTERM inside it are raised when it ends."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if _State.depth == 0:
        _State.saved = {}
        for sig in SIGNALS:
            current = _getsignal(sig)
            if _ours_or_default(current):
                _State.saved[sig] = current
                _setsignal(sig, _hold)
    _State.depth += 1
    try:
        yield
    finally:
        _State.depth -= 1
        if _State.depth == 0:
            for signum, saved in _State.saved.items():
                _setsignal(signum, saved)
            pending, _State.pending = _State.pending, None
            handlers, _State.saved = _State.saved, {}
            if pending is not None:
                _deliver(pending, handlers.get(pending))


def _deliver(signum: int, handler: Callable[..., Any] | int | None) -> None:
    """Act on a held signal as its handler would have."""
    if handler == signal.SIG_DFL and signum == signal.SIGTERM:
        signal.raise_signal(signum)  # the default action: the process ends
        return
    _raise_for(signum)


#: How long :func:`read_ready` waits in one poll() before it lets the interpreter run a
#: signal handler that is due (milliseconds): the longest a signal can go unanswered.
POLL_MS: Final = 200


def fd_of(stream: object) -> int | None:
    """The file descriptor :func:`read_ready` can wait on for ``stream`` (None: it has
    none, e.g. a BytesIO or StringIO, which is read as it is)."""
    try:
        return stream.fileno()  # type: ignore[attr-defined, no-any-return]
    except (AttributeError, OSError, ValueError, io.UnsupportedOperation):
        return None


def read_ready(fd: int, n: int) -> bytes:
    """``os.read(fd, n)`` that a SIGINT or SIGTERM ends even when it does not interrupt
    the wait.

    A blocking read ends on a signal only if the signal lands while that read is in the
    kernel, on the thread doing it. One that lands between the interpreter's last look for
    signals and the read() call, or that the kernel gives to another thread (the zstd
    worker), is taken by Python's C handler, which only marks it due; the read then waits
    for input that may not come, and an idle session ignores SIGTERM until the next key
    (CI saw a recording process so, 30 s after SIGTERM). So the wait is a poll() of at most
    :data:`POLL_MS`, again and again: between two polls the interpreter runs the handler
    that is due (dalog's raise). The read itself starts only when ``fd`` is readable (or
    at end of input / hang-up, when it returns what there is)."""
    poller = select.poll()
    poller.register(fd, select.POLLIN | select.POLLPRI)  # (POLLHUP/POLLERR come anyway)
    while not poller.poll(POLL_MS):
        pass
    return os.read(fd, n)


def idle() -> None:
    """Wait until a signal's handler raises (a server's foreground: Ctrl-C or SIGTERM ends
    it). Sleeps :data:`POLL_MS` at a time, for the reason :func:`read_ready` polls: one
    long sleep is not ended by a signal that lands just before it or on another thread."""
    while True:
        time.sleep(POLL_MS / 1000)


class _Waitable(Protocol[T_co]):
    def result(self) -> T_co: ...
    def add_done_callback(self, fn: Callable[[Any], object], /) -> None: ...


def result_of(future: _Waitable[T_co]) -> T_co:
    """``future.result()`` (a local or a Dask future) once it is done, waited for
    :data:`POLL_MS` at a time, for the reason :func:`read_ready` polls: a signal that lands
    just before the wait, or on the executor's own thread, does not end a wait without a
    timeout, and a long task would keep Ctrl-C or SIGTERM waiting until it ends.

    The wait is on an event the future sets when it is done, not ``result(timeout=...)``:
    Dask's ``result`` with a timeout races its own ``wait_for`` (distributed 2026.11: when
    the task ends as the timeout runs out, ``sync`` raises ``UnboundLocalError`` from its
    own code; ``dalog fit --cluster`` failed so once in the suite). ``result()`` is then
    called on a future that is done, so it returns (or raises the task's error) at once."""
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    while not done.wait(POLL_MS / 1000):
        pass
    return future.result()


def in_critical_section() -> bool:
    """True inside :func:`deferred` (for assertions in tests)."""
    return _State.depth > 0


__all__ = ["POLL_MS", "SIGNALS", "Terminated", "deferrable_interrupts", "deferred",
           "fd_of", "forget_raised", "idle", "in_critical_section", "raised", "read_ready",
           "result_of", "terminate_like_interrupt"]
