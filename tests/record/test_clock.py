"""A page's clock offset from pings: within half the best round trip of the truth,
whatever the delays each way; backwards or empty pings refused."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dalog.errors import ProtocolError
from dalog.record.drivers._clock import MAX_RTT_NS, Ping, estimate

MS = 10**6
delays = st.tuples(st.integers(0, 200 * MS), st.integers(0, 200 * MS),
                   st.integers(0, 5 * MS), st.integers(0, 10**12))


def _ping(offset: int, up: int, down: int, work: int, at: int) -> Ping:
    """A ping sent at page time ``at`` that takes ``up`` to the server, ``work`` there
    and ``down`` back; the server's clock is the page's plus ``offset``."""
    received = at + up + offset
    replied = received + work
    return Ping(sent=at, received=received, replied=replied,
                returned=replied - offset + down)


@settings(max_examples=300, deadline=None)
@given(st.integers(-10**15, 10**15), st.lists(delays, min_size=1, max_size=8))
def test_the_estimate_is_within_half_the_best_round_trip(
        offset: int, legs: list[tuple[int, int, int, int]]) -> None:
    pings = [_ping(offset, up, down, work, at) for up, down, work, at in legs]
    got = estimate(pings)
    best = min(up + down for up, down, _, _ in legs)
    assert got.rtt_ns == best and got.pings == len(pings)
    assert abs(got.offset_ns - offset) <= got.error_bound_ns
    assert got.to_server(1000) == 1000 + got.offset_ns


def test_a_symmetric_ping_gives_the_exact_offset() -> None:
    got = estimate([_ping(-7 * MS, 30 * MS, 30 * MS, MS, 5), _ping(-7 * MS, 90 * MS, 10 * MS,
                                                                   MS, 9)])
    assert got.offset_ns == -7 * MS and got.rtt_ns == 60 * MS


@pytest.mark.parametrize(("pings", "message"), [
    ([], "no clock ping"),
    ([Ping(sent=10, received=5, replied=6, returned=9)], "runs backwards"),
    ([Ping(sent=0, received=5, replied=3, returned=9)], "runs backwards"),
    ([Ping(sent=0, received=0, replied=0, returned=MAX_RTT_NS + 1)], "round trip of"),
    ([Ping(sent=0, received=0, replied=10, returned=5)], "round trip of -5 ns"),
])
def test_bad_pings_are_refused(pings: list[Ping], message: str) -> None:
    with pytest.raises(ProtocolError, match=message):
        estimate(pings)
