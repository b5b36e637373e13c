"""Page messages in order, each applied once: the sequencing of a study station's pages.

A page of the browser study station (the participant page, the experimenter console)
sends every input the moment it happens, each message carrying the session id, the
page's client id and a sequence number (1, 2, ... per client). The page keeps what it sent
until the server acknowledges it; the server keeps, per client, the last number it
applied (:class:`Sequencer`, pure: no I/O, no clock). For each message:

============================ ====================================================
``seq == last + 1``          **apply** it; acknowledge ``seq``
``seq <= last``              a **repeat** (a resend after a reconnect whose
                             acknowledgement was lost): drop it, acknowledge ``last``
``seq > last + 1``           a **gap** (a message lost on the way): refuse it and
                             ask for ``last + 1``; nothing is applied out of order
another session's id         **foreign**: refuse it (a tab left open from an
                             earlier session)
============================ ====================================================

On every (re)connect the page says hello with its session and client id; the answer is
``last`` and the page resends what it holds from ``last + 1`` on. So a reload or a
reconnect resumes where the page was, and no input is applied twice or lost, whatever
the network repeats or drops. Malformed numbers or ids are a
:class:`~dalog.errors.ProtocolError` naming what is wrong.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Final

from dalog.errors import ProtocolError

MAX_ID: Final = 64
MAX_SEQ: Final = 2**53 - 1  # a JavaScript number stays exact below this


class Verdict(enum.Enum):
    APPLY = "apply"
    REPEAT = "repeat"
    GAP = "gap"
    FOREIGN = "foreign"


@dataclass(frozen=True)
class Outcome:
    """What to do with one message, and what to acknowledge (or ask for)."""

    verdict: Verdict
    ack: int  # the last sequence number applied for the client
    message: str = ""

    @property
    def apply(self) -> bool:
        return self.verdict is Verdict.APPLY


def _check_id(what: str, value: object) -> str:
    if not isinstance(value, str) or not value or len(value) > MAX_ID or not all(
            c.isalnum() or c in "-_." for c in value):
        raise ProtocolError(f"{what} must be 1-{MAX_ID} letters, digits or -_. "
                            f"(got {value!r})")
    return value


@dataclass
class Sequencer:
    """The last applied sequence number of every client of one session."""

    session: str
    last: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _check_id("session id", self.session)

    def hello(self, session: object, client: object) -> Outcome:
        """A page (re)connects: where it resumes (``ack``: resend from ``ack + 1``)."""
        name = _check_id("client id", client)
        if _check_id("session id", session) != self.session:
            return Outcome(Verdict.FOREIGN, 0, f"page of session {session!r}, not of "
                                               f"{self.session!r}: reload it")
        return Outcome(Verdict.APPLY, self.last.setdefault(name, 0))

    def offer(self, session: object, client: object, seq: object) -> Outcome:
        """Whether to apply a page's message (see the module doc); records it if so."""
        name = _check_id("client id", client)
        if not isinstance(seq, int) or isinstance(seq, bool) or not 1 <= seq <= MAX_SEQ:
            raise ProtocolError(f"sequence number must be a whole number in [1, {MAX_SEQ}] "
                                f"(got {seq!r})")
        if _check_id("session id", session) != self.session:
            return Outcome(Verdict.FOREIGN, 0, f"message of session {session!r}, not of "
                                               f"{self.session!r}: dropped")
        last = self.last.get(name, 0)
        if seq <= last:
            return Outcome(Verdict.REPEAT, last)
        if seq > last + 1:
            return Outcome(Verdict.GAP, last, f"message {seq} of {name!r} before "
                                              f"{last + 1}: resend from {last + 1}")
        self.last[name] = seq
        return Outcome(Verdict.APPLY, seq)
