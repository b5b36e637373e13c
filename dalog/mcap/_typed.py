"""One pass over a recording's records: what dalog's typed reader checks and yields.

Schemas and channels (top level or in chunks) are checked against dalog's conventions as
they come (a foreign schema or profile says ``not a dalog recording``), each message is
decoded by its channel's validating decoder (depth-checked for a SessionStart's free-form
metadata), ``seq`` must strictly increase, and the summary's statistics must count the
messages the data holds. :class:`dalog.mcap._reader.Recording` runs a pass per iteration.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Container, Iterator
from typing import Any, Final, NamedTuple, Protocol

import msgspec

from dalog import events as ev
from dalog.errors import FileFormatError
from dalog.events import codec, side, upcast
from dalog.mcap import _records as r
from dalog.mcap import limits
from dalog.mcap.decode import fast_decoder
from dalog.mcap.scan import Scanner

PROFILE: Final = "dalog"
SCHEMA_ENCODING: Final = "jsonschema"
MESSAGE_ENCODING: Final = "json"



class Message(NamedTuple):
    """One message of a recording: the typed event, its topic, its log time."""

    event: ev.Event
    topic: str
    log_time_ns: int


class RawMessage(NamedTuple):
    """A message read but not decoded (see
    :meth:`dalog.mcap._reader.Recording.messages_skipping`)."""

    topic: str
    log_time_ns: int
    data: bytes
    schema: str
    #: the MCAP publish time (read for side streams, whose capture time it is; else -1)
    publish_time_ns: int = -1

    @property
    def is_side(self) -> bool:
        """True for a message of a side stream (:mod:`dalog.events.side`)."""
        return self.schema in side.STREAMS

    def decode_side(self) -> side.Side:
        """A side stream's message decoded and validated; FileFormatError if it fails."""
        try:
            return side.decode(self.schema, self.data)
        except msgspec.DecodeError as exc:
            raise FileFormatError(f"topic {self.topic}: message fails schema {self.schema}: "
                                  f"{exc}") from None

    def decode(self) -> Message:
        """The message decoded and validated like any other; FileFormatError if it fails."""
        cls = codec.TYPES_BY_SCHEMA.get(self.schema)
        if cls is None:
            raise FileFormatError(f"topic {self.topic}: unknown schema {self.schema}")
        try:
            event = _decoder(cls)(self.data)
        except (msgspec.DecodeError, _TooDeep) as exc:
            raise FileFormatError(f"topic {self.topic}: message fails schema {self.schema}: "
                                  f"{exc}") from None
        return Message(event, self.topic, self.log_time_ns)


class _SeqOnly(msgspec.Struct):
    seq: int


_SEQ_ONLY: Final = msgspec.json.Decoder(_SeqOnly).decode
#: How dalog writes every event: ``..., "seq":N,"turn":M}`` last (the Structs' order).
_SEQ_TAIL: Final = re.compile(rb',"seq":(0|[1-9][0-9]{0,15}),"turn":(?:0|[1-9][0-9]{0,15})\}\Z')


def raw_seq(data: bytes) -> int:
    """The ``seq`` of an event's JSON without decoding it: read off the tail dalog
    writes, else by a decoder that skips every other field (any field order); raises
    ``msgspec.DecodeError`` if the JSON has none."""
    m = _SEQ_TAIL.search(data, max(0, len(data) - 48))
    return int(m.group(1)) if m is not None else _SEQ_ONLY(data).seq


class _TooDeep(Exception):
    """Internal: a message nested deeper than limits.MAX_JSON_DEPTH."""


def _decoder(cls: type[ev.Event]) -> Callable[[bytes], ev.Event]:
    """The decoder of a type; a SessionStart's free-form metadata is depth-checked first
    (no other event can nest: its schema stops the decoder at the first wrong level)."""
    decode = fast_decoder(cls)
    if cls is not ev.SessionStart:
        return decode
    return _depth_checked(decode)


def _depth_checked(decode: Callable[[bytes], ev.Event]) -> Callable[[bytes], ev.Event]:
    def checked(data: bytes) -> ev.Event:
        why = limits.too_deep(data)
        if why is not None:
            raise _TooDeep(why)
        return decode(data)

    return checked


class _Channel(NamedTuple):
    topic: str
    decode: Callable[[bytes], Any] | None  # None: a side stream (never decoded here)
    schema: str


class Owner(Protocol):
    """What a pass needs of the recording that runs it (:class:`dalog.mcap._reader.Recording`):
    its strictness, the header it reads, and its one-line errors."""

    lenient: bool
    profile: str | None
    library: str

    def _error(self, what: str, offset: int | None = None, topic: str | None = None,
               chunk: int | None = None) -> FileFormatError: ...


class Reading:
    """One pass over a recording: schemas, channels, messages, the summary's count."""

    def __init__(self, rec: Owner, scanner: Scanner, full: bool,
                 skip: Container[str]) -> None:
        self.rec, self.scanner, self.full, self.skip = rec, scanner, full, skip
        self.schemas: dict[int, tuple[str, str]] = {}  # id -> name, encoding
        self.channels: dict[int, _Channel] = {}
        self.count = 0  # messages read, once the pass is over
        #: channels defined by top-level records (old unchunked files): where a damaged
        #: file may resynchronise on a message record
        self.top_channels: set[int] = set()
        scanner.channels = self.top_channels

    def header(self, buf: bytes, body: int, end: int) -> None:
        """The header of a stream read once (a pipe): its profile is checked now."""
        try:
            header = r.parse(r.OP_HEADER, buf, body, end)
        except r.Corrupt as exc:
            raise self.rec._error(f"bad header: {exc}", 8) from None
        assert isinstance(header, r.Header)
        self.rec.profile, self.rec.library = header.profile, header.library
        if header.profile not in ("", PROFILE):
            raise self.rec._error(f"not a dalog recording: profile {header.profile!r}")
        self.scanner.known_only = header.profile == PROFILE

    def define(self, op: int, buf: bytes, body: int, end: int, at: int, chunk: int | None
               ) -> None:
        """A schema or channel record (top level or in the chunk at byte ``chunk``)."""
        try:
            if op == r.OP_SCHEMA:
                self.schema(buf, body, end)
            else:
                self.channel(buf, body, end, at, chunk)
        except r.Corrupt as exc:
            raise self.rec._error(f"bad {r.NAMES[op]}: {exc}", at, chunk=chunk) from None

    def schema(self, buf: bytes, body: int, end: int) -> None:
        if body + 2 > end:
            raise r.Corrupt("schema record too short")
        (sid,) = r.U16(buf, body)
        name, pos = r.string_at(buf, body + 2, end)
        encoding, pos = r.string_at(buf, pos, end)
        if sid == 0:
            raise r.Corrupt("schema id 0")
        if self.schemas.get(sid, (name, encoding)) != (name, encoding):
            raise r.Corrupt(f"schema id {sid} redefined")
        self.schemas[sid] = name, encoding

    def channel(self, buf: bytes, body: int, end: int, at: int, chunk: int | None) -> None:
        error = self.rec._error
        if body + 4 > end:
            raise r.Corrupt("channel record too short")
        cid, sid = r.U16X2(buf, body)
        topic, pos = r.string_at(buf, body + 4, end)
        encoding, pos = r.string_at(buf, pos, end)
        r.string_map_at(buf, pos, end)
        if sid == 0:
            raise error(f"not a dalog recording: channel {cid} on topic {topic} has no "
                        "schema", at, None, chunk)
        known_schema = self.schemas.get(sid)
        if known_schema is None:
            raise error(f"channel {cid} has no known schema (id {sid})", at, topic, chunk)
        schema, schema_encoding = known_schema
        cls = codec.TYPES_BY_SCHEMA.get(schema)
        if cls is None and schema in side.STREAMS:
            self.side_channel(cid, topic, encoding, schema, schema_encoding, at, chunk)
            return
        if cls is None:
            raise error(f"not a dalog recording: schema {schema!r} on topic {topic}", at,
                        None, chunk)
        if schema_encoding != SCHEMA_ENCODING:
            raise error(f"schema {schema!r} has encoding {schema_encoding!r}, not "
                        f"{SCHEMA_ENCODING}", at, topic, chunk)
        decode = _decoder(cls)
        if ev.TOPICS[cls] != topic:
            v1 = upcast.decoder_v1(cls) if upcast.is_v1_topic(cls, topic) else None
            if v1 is None:
                raise error(f"schema {schema} belongs on topic {ev.TOPICS[cls]}", at,
                            topic, chunk)
            decode = _depth_checked(v1) if cls is ev.SessionStart else v1
        if encoding != MESSAGE_ENCODING:
            raise error(f"message encoding {encoding!r}, not {MESSAGE_ENCODING}", at,
                        topic, chunk)
        known = self.channels.get(cid)
        if known is not None and (known.topic, known.schema) != (topic, schema):
            raise error(f"channel id {cid} redefined", at, topic, chunk)
        self.channels[cid] = _Channel(topic, decode, schema)
        if chunk is None:
            self.top_channels.add(cid)

    def side_channel(self, cid: int, topic: str, encoding: str, schema: str,
                     schema_encoding: str, at: int, chunk: int | None) -> None:
        """A channel of a side stream (:mod:`dalog.events.side`): on its own topic, JSON."""
        error = self.rec._error
        want = side.STREAMS[schema].topic
        if topic != want:
            raise error(f"schema {schema} belongs on topic {want}", at, topic, chunk)
        if schema_encoding != SCHEMA_ENCODING or encoding != MESSAGE_ENCODING:
            raise error(f"side stream {schema} must be {MESSAGE_ENCODING} with a "
                        f"{SCHEMA_ENCODING} schema", at, topic, chunk)
        known = self.channels.get(cid)
        if known is not None and (known.topic, known.schema) != (topic, schema):
            raise error(f"channel id {cid} redefined", at, topic, chunk)
        self.channels[cid] = _Channel(topic, None, schema)
        if chunk is None:
            self.top_channels.add(cid)

    def run(self) -> Iterator[Message | ev.Event | RawMessage]:
        rec, scanner, full, skip = self.rec, self.scanner, self.full, self.skip
        channels = self.channels
        error = rec._error
        unpack_msg = r.MESSAGE_HEAD
        decode_errors = (msgspec.DecodeError, _TooDeep, RecursionError)
        op_message, op_chunk = r.OP_MESSAGE, r.OP_CHUNK
        definitions = (r.OP_SCHEMA, r.OP_CHANNEL)
        max_message = limits.MAX_MESSAGE_BYTES + 22
        known_only = scanner.known_only

        last_seq = -1
        count = 0
        # (a lenient reader leaves seq to the protocol check, which warns instead)
        seq_checked = not rec.lenient

        def message(data: bytes, body: int, end: int, at: int, chunk: int | None
                    ) -> Message | ev.Event | RawMessage | None:
            """One message record (top level or in a chunk at byte ``chunk``)."""
            nonlocal last_seq, count
            if not 22 <= end - body <= max_message:
                raise error("message record too short" if end - body < 22 else
                            f"message of {end - body - 22} bytes (limit "
                            f"{limits.MAX_MESSAGE_BYTES})", at, chunk=chunk)
            cid, _, log_time = unpack_msg(data, body)
            ch = channels.get(cid)
            if ch is None:
                raise error(f"message on undefined channel {cid}", at, chunk=chunk)
            topic, decode, schema = ch
            count += 1
            if decode is None:  # a side stream: raw if asked for, else passed over
                if topic not in skip:
                    return None
                return RawMessage(topic, log_time, data[body + 22:end], schema,
                                  r.U64(data, body + 14)[0])
            if topic in skip:  # not decoded, but its seq is checked like any event's
                raw = data[body + 22:end]
                if seq_checked:
                    try:
                        seq = raw_seq(raw)
                    except msgspec.DecodeError as exc:
                        raise error(f"message fails schema {schema}: {exc}", at, topic,
                                    chunk) from None
                    if seq <= last_seq:
                        raise error(f"seq {seq} after seq {last_seq}", at, topic, chunk)
                    last_seq = seq
                return RawMessage(topic, log_time, raw, schema)
            try:
                event = decode(data[body + 22:end])
            except decode_errors as exc:
                if isinstance(exc, RecursionError):
                    exc = _TooDeep("JSON nested too deep")
                raise error(f"message fails schema {schema}: {exc}", at, topic,
                            chunk) from None
            seq = event.seq
            if seq <= last_seq and seq_checked:
                raise error(f"seq {seq} after seq {last_seq}", at, topic, chunk)
            last_seq = seq
            return Message(event, topic, log_time) if full else event

        first = True
        for op, buf, body, end, at in scanner:
            if first:
                first = False
                if op != r.OP_HEADER:
                    raise error(f"first record has opcode {op:#04x}, not a header", at)
                if rec.profile is None:
                    self.header(buf, body, end)
                continue
            if op == op_message:
                if (m := message(buf, body, end, at, None)) is not None:
                    yield m
            elif op == op_chunk:
                ipos = 0
                while ipos < end:
                    if ipos + 9 > end:
                        raise error("truncated record in chunk", ipos, chunk=at)
                    iop, ilength = r.REC(buf, ipos)
                    ibody = ipos + 9
                    iend = ibody + ilength
                    if iend > end:
                        raise error("record extends past its chunk", ipos, chunk=at)
                    if iop == op_message:
                        if (m := message(buf, ibody, iend, ipos, at)) is not None:
                            yield m
                    elif iop in definitions:
                        self.define(iop, buf, ibody, iend, ipos, at)
                    elif known_only:
                        raise error(f"record with opcode {iop:#04x} in a chunk", ipos,
                                    chunk=at)
                    ipos = iend
            elif op in definitions:
                self.define(op, buf, body, end, at, None)
            elif op == r.OP_STATISTICS:
                self.statistics(buf, body, end, at, count)
        self.count = count

    def statistics(self, buf: bytes, body: int, end: int, at: int, count: int) -> None:
        """The summary must count the messages the data holds."""
        try:
            stats = r.parse(r.OP_STATISTICS, buf, body, end)
        except r.Corrupt as exc:
            raise self.rec._error(f"bad Statistics: {exc}", at) from None
        assert isinstance(stats, r.Statistics)
        if stats.message_count != count:
            raise self.rec._error(f"the summary counts {stats.message_count} messages, the "
                                  f"data holds {count}", at)
