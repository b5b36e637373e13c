"""A page's clock against the server's: the offset measured at connect (NTP's estimate).

A browser stamps its camera frames and sound with its own clock (``performance.now()``
plus its time origin); the recording's log times are the server's. At connect the page
and the server exchange a few pings: the page sends at ``sent`` (its clock), the server
receives at ``received`` and replies at ``replied`` (its clock), the page gets the reply
at ``returned``. For each ping

* round trip ``rtt = (returned - sent) - (replied - received)`` (time on the wire),
* offset ``((received - sent) + (replied - returned)) / 2`` (server minus page),

and the ping with the smallest round trip gives the estimate (its error is at most half
that round trip, whatever the split of the delay between the two ways). Pure: times are
integers in nanoseconds, given; a ping that runs backwards is a
:class:`~dalog.errors.ProtocolError`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

from dalog.errors import ProtocolError

#: A ping with a longer round trip says little about the offset: refused.
MAX_RTT_NS: Final = 10 * 10**9


@dataclass(frozen=True)
class Ping:
    sent: int  # page clock
    received: int  # server clock
    replied: int  # server clock
    returned: int  # page clock

    @property
    def rtt(self) -> int:
        return (self.returned - self.sent) - (self.replied - self.received)

    @property
    def offset(self) -> float:
        return ((self.received - self.sent) + (self.replied - self.returned)) / 2


@dataclass(frozen=True)
class Offset:
    """Server clock minus page clock, from the ping with the smallest round trip."""

    offset_ns: int
    rtt_ns: int
    pings: int

    @property
    def error_bound_ns(self) -> int:
        """The most the estimate can be off: half the chosen round trip."""
        return (self.rtt_ns + 1) // 2

    def to_server(self, page_ns: int) -> int:
        """A page time on the server's clock."""
        return page_ns + self.offset_ns


def estimate(pings: Sequence[Ping]) -> Offset:
    """The offset of a page's clock (see the module doc)."""
    if not pings:
        raise ProtocolError("no clock ping: the page must ping before sending media")
    for i, p in enumerate(pings):
        if p.returned < p.sent or p.replied < p.received:
            raise ProtocolError(f"clock ping {i} runs backwards (sent {p.sent}, returned "
                                f"{p.returned}; received {p.received}, replied {p.replied})")
        if not 0 <= p.rtt <= MAX_RTT_NS:
            raise ProtocolError(f"clock ping {i} has a round trip of {p.rtt} ns (expected "
                                f"0 to {MAX_RTT_NS} ns)")
    best = min(pings, key=lambda p: p.rtt)
    return Offset(offset_ns=round(best.offset), rtt_ns=best.rtt, pings=len(pings))
