"""The typed-event layer: a dalog recording read as a stream of validated events.

On top of the MCAP framing (:class:`dalog.mcap.scan.Scanner`, the same framing as the
generic record layer of :mod:`dalog.mcap.stream`), this reader accepts only dalog's
conventions and refuses anything else in one line: the header profile ``dalog`` (or
none), schemas ``dalog.<Type>`` with encoding ``jsonschema`` on their own topic (v1's
``/session`` through :mod:`dalog.upcast`), messages ``json`` that decode into the type of
their channel's schema (:func:`dalog.mcap.decode.fast_decoder`), ``seq`` strictly
increasing in file order (= write order; log times are not sorted). A foreign file says
``not a dalog recording: profile X`` or ``schema Y on topic Z``.

Reading streams the file: a :class:`Recording` holds nothing but its name and header;
each iteration reads the file again from its start in blocks (bounded memory whatever
the file's size) and checks it to its end: CRCs, the summary's message count, nothing
appended after the footer. An unfinished file (no footer) gives every message of its
complete records (groups), then one :class:`UnfinishedRecordingWarning` naming the
trailing bytes dropped and any damaged bytes skipped.
"""

from __future__ import annotations

import io
import os
import warnings
from collections.abc import Callable, Container, Iterator
from contextlib import contextmanager
from typing import IO, Any, Final, NamedTuple, cast

import msgspec

from dalog import codec, upcast
from dalog import events as ev
from dalog.errors import FileFormatError
from dalog.mcap import limits
from dalog.mcap import records as r
from dalog.mcap.decode import fast_decoder
from dalog.mcap.scan import Damaged, Scanner, tail_is_footer
from dalog.mcap.source import Source, name_of, open_path

PROFILE: Final = "dalog"
SCHEMA_ENCODING: Final = "jsonschema"
MESSAGE_ENCODING: Final = "json"


class DalogWarning(UserWarning):
    """Root of dalog's warnings."""


class UnfinishedRecordingWarning(DalogWarning):
    """A recording has no footer (a crash or a copy in progress): every complete message
    is read; the warning names the trailing bytes dropped and damaged bytes skipped."""


class Message(NamedTuple):
    """One message of a recording: the typed event, its topic, its log time."""

    event: ev.Event
    topic: str
    log_time_ns: int


class RawMessage(NamedTuple):
    """A message read but not decoded (see :meth:`Recording.messages_skipping`)."""

    topic: str
    log_time_ns: int
    data: bytes
    schema: str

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
    decode: Callable[[bytes], Any]
    schema: str


class _Everything:
    """A container of every topic (to read without decoding anything)."""

    def __contains__(self, item: object) -> bool:
        return True


_EVERYTHING: Final = _Everything()


class Recording:
    """A recording opened for reading (its header read; see the module doc).

    ``finished``: the file ends with a footer and the magic. ``trailing_bytes``: bytes at
    the end of an unfinished file that are no complete record (0 for a finished one);
    ``skipped``: byte ranges of damaged records an unfinished file's reader skipped.
    Both are known once the file was read to its end (else the framing is read for them).
    A stream source is read from where it was when opened (seekable streams can be
    read again).
    """

    def __init__(self, source: Source) -> None:
        self.name = name_of(source)
        self._path = source if isinstance(source, str | os.PathLike) else None
        self._stream: IO[bytes] | None = None if self._path is not None else cast(
            IO[bytes], source)
        with self._open() as stream:
            self._start = _tell(stream)
            self.finished = bool(tail_is_footer(stream))
            self._seekable = self._start is not None
            # a pipe cannot be read twice: its header is checked when it is read
            self.profile, self.library = (self._header(stream) if self._seekable
                                          else (None, ""))
        self._done: tuple[int, list[tuple[int, int]]] | None = None  # trailing, skipped
        if self.profile not in (None, "", PROFILE):
            raise FileFormatError(f"{self.name}: not a dalog recording: profile "
                                  f"{self.profile!r}")

    # ---- opening

    @contextmanager
    def _open(self) -> Iterator[IO[bytes]]:
        """The file opened again (closed after), or the caller's stream (left open)."""
        if self._path is not None:
            with open_path(self._path) as stream:
                yield stream
        else:
            assert self._stream is not None
            yield self._stream

    def _rewind(self, stream: IO[bytes]) -> None:
        if self._stream is not None and self._seekable:
            stream.seek(self._start or 0)

    def _header(self, stream: IO[bytes]) -> tuple[str | None, str]:
        """The header's profile and library (profile None: the file ends within it)."""
        scanner = Scanner(stream, finished=False)
        try:
            for op, buf, body, end, at in scanner:
                if op != r.OP_HEADER:
                    raise self._error(f"first record has opcode {op:#04x}, not a header", at)
                header = r.parse(op, buf, body, end)
                assert isinstance(header, r.Header)
                return header.profile, header.library
        except Damaged as exc:
            raise self._error(exc.what, exc.offset) from None
        except r.Corrupt as exc:
            raise self._error(f"bad header: {exc}", 8) from None
        finally:
            self._rewind(stream)
        return None, ""

    def _error(self, what: str, offset: int | None = None, topic: str | None = None,
               chunk: int | None = None) -> FileFormatError:
        where = [self.name]
        if topic is not None:
            where.append(f"topic {topic}")
        if chunk is not None:
            where.append(f"chunk at byte {chunk}, record at byte {offset} of its data")
        elif offset is not None:
            where.append(f"byte {offset}")
        return FileFormatError(f"{': '.join(where)}: {what}")

    # ---- what is known once read

    @property
    def trailing_bytes(self) -> int:
        return self._scanned()[0]

    @property
    def skipped(self) -> list[tuple[int, int]]:
        return self._scanned()[1]

    def _scanned(self) -> tuple[int, list[tuple[int, int]]]:
        if self._done is None:
            for _ in self._messages(False, _EVERYTHING, warn=False):
                pass
        assert self._done is not None
        return self._done

    def _warn(self) -> None:
        trailing, skipped = self._scanned()
        damaged = "".join(f"; skipped damaged bytes {a}-{b} ({b - a} bytes)"
                          for a, b in skipped)
        warnings.warn(UnfinishedRecordingWarning(
            f"{self.name}: unfinished recording (no footer); {trailing} trailing bytes "
            f"of an incomplete record dropped{damaged}; every complete message is read"),
            stacklevel=3)

    # ---- reading

    def messages(self, *, warn: bool = True) -> Iterator[Message]:
        """Every message in write order (an unfinished file warns once, at the end)."""
        return cast(Iterator[Message], self._messages(True, (), warn=warn))

    def messages_skipping(self, skip: Container[str], *, warn: bool = True
                          ) -> Iterator[Message | RawMessage]:
        """:meth:`messages`, but those on a topic in ``skip`` are not decoded: they come as
        :class:`RawMessage` (decode one with :meth:`RawMessage.decode`). For readers that
        need few of a topic's messages, e.g. the last Q snapshots of a long session."""
        return cast(Iterator[Message | RawMessage], self._messages(True, skip, warn=warn))

    def events(self, *, warn: bool = True) -> Iterator[ev.Event]:
        """Every event in write order (an unfinished file warns once, at the end)."""
        return cast(Iterator[ev.Event], self._messages(False, (), warn=warn))

    def metadata(self) -> list[tuple[str, dict[str, str]]]:
        """The metadata records (name, values) of the data section, in file order."""
        out: list[tuple[str, dict[str, str]]] = []
        with self._open() as stream:
            self._rewind(stream)
            scanner = Scanner(stream, finished=self.finished)
            try:
                for op, buf, body, end, at in scanner:
                    if op == r.OP_METADATA:
                        try:
                            record = r.parse(op, buf, body, end)
                        except r.Corrupt as exc:
                            raise self._error(f"bad metadata record: {exc}", at) from None
                        assert isinstance(record, r.Metadata)
                        out.append((record.name, record.metadata))
                    elif op == r.OP_DATA_END:
                        break
            except Damaged as exc:
                raise self._error(exc.what, exc.offset) from None
        return out

    def _messages(self, full: bool, skip: Container[str], *, warn: bool
                  ) -> Iterator[Message | ev.Event | RawMessage]:
        with self._open() as stream:
            self._rewind(stream)
            scanner = Scanner(stream, finished=self.finished if self._seekable else None)
            scanner.known_only = self.profile == PROFILE
            reading = _Reading(self, scanner, full, skip)
            try:
                yield from reading.run()
            except Damaged as exc:
                raise self._error(exc.what, exc.offset) from None
            except r.Corrupt as exc:  # pragma: no cover - each parse names its record
                raise self._error(str(exc)) from None
            self._done = (scanner.trailing, scanner.skipped)
            self.finished = bool(scanner.finished)
        if self.profile not in (None, PROFILE) and reading.count == 0:
            raise self._error("not a dalog recording: an MCAP file without messages "
                              f"(profile {self.profile!r})")
        if warn and (not self.finished or scanner.skipped):
            self._warn()


def _tell(stream: IO[bytes]) -> int | None:
    try:
        return stream.tell()
    except (OSError, AttributeError, io.UnsupportedOperation):
        return None


class _Reading:
    """One pass over a recording: schemas, channels, messages, the summary's count."""

    def __init__(self, rec: Recording, scanner: Scanner, full: bool,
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

        def message(data: bytes, body: int, end: int, at: int, chunk: int | None
                    ) -> Message | ev.Event | RawMessage:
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
            if topic in skip:
                return RawMessage(topic, log_time, data[body + 22:end], schema)
            try:
                event = decode(data[body + 22:end])
            except decode_errors as exc:
                if isinstance(exc, RecursionError):
                    exc = _TooDeep("JSON nested too deep")
                raise error(f"message fails schema {schema}: {exc}", at, topic,
                            chunk) from None
            seq = event.seq
            if seq <= last_seq:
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
                yield message(buf, body, end, at, None)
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
                        yield message(buf, ibody, iend, ipos, at)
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


def open_recording(source: Source) -> Recording:
    """Open a recording (a path or a binary stream): its header is read and checked."""
    return Recording(source)


def iter_messages(source: Source, *, raw_topics: Container[str] = ()
                  ) -> Iterator[Message | RawMessage]:
    """Every message of a recording in write order, streamed; those on ``raw_topics``
    undecoded (:class:`RawMessage`). Warns once, at the end, if it is unfinished."""
    return open_recording(source).messages_skipping(raw_topics)


def read_messages(source: Source) -> Iterator[Message]:
    """Every message of a recording in write order, streamed (warns once, at the end, if
    it is unfinished)."""
    return open_recording(source).messages()


def iter_events(source: Source) -> Iterator[ev.Event]:
    """Every event of a recording in write order, streamed (warns once, at the end, if it
    is unfinished)."""
    return open_recording(source).events()


#: The name read_events had before streaming (it streams too).
read_events = iter_events


def session_start(source: Source) -> ev.SessionStart:
    """The SessionStart that opens a recording (FileFormatError if the first event is not)."""
    recording = open_recording(source)
    first = next(recording.messages(warn=False), None)
    if first is None:
        raise FileFormatError(f"{recording.name}: no events, so no session start")
    if not isinstance(first.event, ev.SessionStart):
        raise FileFormatError(
            f"{recording.name}: topic {first.topic}: first event is "
            f"{ev.kind_of(type(first.event))}, not a session start")
    return first.event
