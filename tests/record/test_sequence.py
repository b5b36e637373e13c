"""The sequencing of a study station's page messages: whatever the network repeats, drops
or reorders, and however often the page reconnects, every input is applied once, in order."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dalog.errors import ProtocolError
from dalog.record.drivers._sequence import Sequencer, Verdict

#: What the network does to one message in flight: deliver it, deliver it twice, drop it,
#: or hold it back until after the next one; "reconnect" makes the page say hello again.
ACTIONS = st.sampled_from(["deliver", "twice", "drop", "hold", "reconnect"])


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 30), st.lists(ACTIONS, max_size=120))
def test_every_input_is_applied_once_and_in_order(n: int, network: list[str]) -> None:
    server = Sequencer("S20")
    applied: list[int] = []
    outbox = list(range(1, n + 1))  # the page's unacknowledged messages, in order
    acked = 0
    held: list[int] = []

    def arrive(seq: int) -> None:
        nonlocal acked
        out = server.offer("S20", "participant", seq)
        if out.apply:
            applied.append(seq)
        assert out.ack <= len(applied)
        acked = max(acked, out.ack)

    pending = list(outbox)
    for action in network:
        if action == "reconnect":
            hello = server.hello("S20", "participant")
            pending = [s for s in outbox if s > hello.ack]
            held.clear()
            continue
        if not pending:
            break
        seq = pending.pop(0)
        if action == "hold":
            held.append(seq)
            continue
        if action != "drop":
            arrive(seq)
            if action == "twice":
                arrive(seq)
        for late in held:
            arrive(late)
        held.clear()
    # the page reconnects until everything is acknowledged (a real network delivers)
    for _ in range(n + 1):
        hello = server.hello("S20", "participant")
        for seq in (s for s in outbox if s > hello.ack):
            arrive(seq)
    assert applied == list(range(1, n + 1))
    assert server.hello("S20", "participant").ack == n


def test_the_verdicts() -> None:
    s = Sequencer("S20")
    assert s.hello("S20", "console").ack == 0
    assert s.offer("S20", "console", 1).verdict is Verdict.APPLY
    assert s.offer("S20", "console", 1).verdict is Verdict.REPEAT
    gap = s.offer("S20", "console", 3)
    assert gap.verdict is Verdict.GAP and gap.ack == 1 and "resend from 2" in gap.message
    assert s.offer("S20", "console", 2).verdict is Verdict.APPLY
    # clients are numbered apart
    assert s.offer("S20", "participant", 1).verdict is Verdict.APPLY
    foreign = s.offer("S19", "console", 3)
    assert foreign.verdict is Verdict.FOREIGN and "not of 'S20'" in foreign.message
    assert s.last == {"console": 2, "participant": 1}
    assert s.hello("S19", "console").verdict is Verdict.FOREIGN


@pytest.mark.parametrize(("client", "seq", "message"), [
    ("console", 0, "sequence number must be a whole number"),
    ("console", True, "sequence number"),
    ("console", 1.0, "sequence number"),
    ("console", 2**53, "sequence number"),
    ("", 1, "client id must be"),
    ("a" * 65, 1, "client id must be"),
    ("con sole", 1, "client id must be"),
    (None, 1, "client id must be"),
])
def test_malformed_messages_are_refused_naming_what(client: object, seq: object,
                                                    message: str) -> None:
    s = Sequencer("S20")
    with pytest.raises(ProtocolError, match=message):
        s.offer("S20", client, seq)
    assert s.last == {}
    with pytest.raises(ProtocolError, match="session id must be"):
        Sequencer("S 20")
