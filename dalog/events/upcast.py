"""Reading recordings of older schema versions as today's events (pure, no I/O).

Schema v1 (dalog 0.1.x) differs from v2 in three ways (:mod:`dalog.events`):

* SessionStart and SessionEnd shared the topic ``/session`` (v2: ``/session/start`` and
  ``/session/end``). A reader that meets a channel on ``/session`` knows the file is v1.
* SessionStart had no ``rng`` field: its learner drew with ``dalog.rng.v1`` (BLAKE2b).
* SessionStart's seed could be any integer below 2**63 (v2: below 2**53).

:func:`decoder_v1` gives, for a v1 schema, a function from the message bytes to the v2
event: it validates the bytes against the v1 definition (kept here, frozen), then builds
the v2 event with ``rng = "dalog.rng.v1"`` and ``schema_version = 1`` (so ``dalog info``
says where it came from). The v2 Struct is built by its constructor, which does not check
the v2 seed bound: a v1 seed above 2**53 survives reading and verifying; writing it into
a new (v2) file is refused, with a message saying to choose ``--seed``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any, Final

import msgspec

from dalog import events as ev

#: Schema version of the files this module reads.
V1: Final = 1


class SessionStartV1(msgspec.Struct, frozen=True, kw_only=True, tag_field="kind",
                     tag="session_start", forbid_unknown_fields=True):
    """SessionStart as schema v1 defined it."""

    seq: ev.Count
    turn: ev.Count
    learner: ev.Name
    params: dict[str, ev.ParamValue]
    seed: Annotated[int, msgspec.Meta(ge=0, le=2**63 - 1)]
    world: ev.World
    participant: str
    dalog_version: str
    experiment: str = ""
    operator: str = ""
    lexicon: str = ""
    metadata: dict[str, Any] = {}
    schema_version: int = 1


def session_start_from_v1(old: SessionStartV1) -> ev.SessionStart:
    """The v2 SessionStart of a v1 one (draws ``dalog.rng.v1``, schema_version 1)."""
    fields = msgspec.structs.asdict(old)
    return ev.SessionStart(**fields, rng="dalog.rng.v1")


def _start_v1(data: bytes) -> ev.Event:
    return session_start_from_v1(msgspec.json.decode(data, type=SessionStartV1))


_END: Final = msgspec.json.Decoder(ev.SessionEnd)

#: The v1 decoders of the types whose v1 form differs from v2, by type.
_V1_DECODERS: Final[dict[type[ev.Event], Callable[[bytes], ev.Event]]] = {
    ev.SessionStart: _start_v1,
    ev.SessionEnd: _END.decode,
}


def is_v1_topic(cls: type[ev.Event], topic: str) -> bool:
    """True when ``topic`` is where schema v1 put events of type ``cls``."""
    return ev.V1_TOPICS.get(cls) == topic


def decoder_v1(cls: type[ev.Event]) -> Callable[[bytes], ev.Event] | None:
    """The decoder of a v1 message of type ``cls`` into its v2 event, or None when the
    v2 decoder reads v1 messages of that type as they are."""
    return _V1_DECODERS.get(cls)
