"""JSON encoding of events and the JSON Schemas generated from them.

Pure: no file I/O here (``dalog.events.schemas`` writes ``schemas/``). The MCAP adapter uses
:func:`encode`, :func:`decoder_for` and :func:`json_schema`.
"""

from __future__ import annotations

import json
from functools import cache
from typing import Any, Final

import msgspec

from dalog import events as ev
from dalog.errors import DalogError

_ENCODER: Final = msgspec.json.Encoder()

#: Event type by versioned schema name (``dalog.Decision`` -> Decision).
TYPES_BY_SCHEMA: Final[dict[str, type[ev.Event]]] = {
    ev.schema_name(t): t for t in ev.EVENT_TYPES
}


def encode(event: ev.Event) -> bytes:
    """The message bytes of an event (compact JSON, field order fixed by the Struct)."""
    return _ENCODER.encode(event)


@cache
def decoder_for(cls: type[ev.Event]) -> msgspec.json.Decoder[Any]:
    """A validating decoder for one event type (cached)."""
    return msgspec.json.Decoder(cls)


def decode(cls: type[ev.Event], data: bytes) -> ev.Event:
    """Decode and validate one message; raises ``msgspec.ValidationError``/``DecodeError``."""
    result: ev.Event = decoder_for(cls).decode(data)
    return result


@cache
def json_schema(cls: type[msgspec.Struct]) -> dict[str, Any]:
    """The JSON Schema of an event type with the object at the root and ``$defs`` kept.

    ``msgspec.json.schema`` returns ``{"$ref": "#/$defs/X", "$defs": {...}}``; MCAP's
    ``jsonschema`` encoding wants the object itself at the root, so it is inlined there.
    """
    raw = msgspec.json.schema(cls)
    defs: dict[str, Any] = dict(raw.get("$defs", {}))
    ref = raw.get("$ref")
    if ref is None:
        root = {k: v for k, v in raw.items() if k != "$defs"}
    else:
        root = dict(defs.pop(ref.rsplit("/", 1)[-1]))
    schema: dict[str, Any] = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": f"dalog.{cls.__name__}.v{ev.SCHEMA_VERSION}",
        **root,
    }
    schema["title"] = ev.schema_name(cls)
    schema["x-dalog-schema-version"] = ev.SCHEMA_VERSION
    if defs:
        schema["$defs"] = defs
    return schema


def schema_bytes(cls: type[msgspec.Struct]) -> bytes:
    """The schema as stored in MCAP and in ``schemas/`` (stable, sorted keys, indented)."""
    return (json.dumps(json_schema(cls), indent=2, sort_keys=True) + "\n").encode()


def schema_filename(cls: type[msgspec.Struct]) -> str:
    """File name under ``schemas/``: versioned, e.g. ``dalog.Decision.v1.schema.json``."""
    return f"{ev.schema_name(cls)}.v{ev.SCHEMA_VERSION}.schema.json"


class SchemaDriftError(DalogError):
    """``schemas/`` does not match the event Structs."""

    exit_code = 1
