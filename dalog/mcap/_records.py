"""The MCAP format itself: magic, opcodes, every record type, and how each is parsed and
serialised (MCAP specification, https://mcap.dev/spec). Pure: bytes in, tuples out.

A record's body is parsed within its ``[body, end)`` bounds; bytes after its last field
are ignored (the specification allows records to grow new fields), and a field that
would run past the end is :class:`Corrupt`. The record tuples carry the fields under the
specification's names, so the conformance suite compares them field by field.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable
from typing import Final, NamedTuple

MAGIC: Final = b"\x89MCAP0\r\n"

OP_HEADER: Final = 0x01
OP_FOOTER: Final = 0x02
OP_SCHEMA: Final = 0x03
OP_CHANNEL: Final = 0x04
OP_MESSAGE: Final = 0x05
OP_CHUNK: Final = 0x06
OP_MESSAGE_INDEX: Final = 0x07
OP_CHUNK_INDEX: Final = 0x08
OP_ATTACHMENT: Final = 0x09
OP_ATTACHMENT_INDEX: Final = 0x0A
OP_STATISTICS: Final = 0x0B
OP_METADATA: Final = 0x0C
OP_METADATA_INDEX: Final = 0x0D
OP_SUMMARY_OFFSET: Final = 0x0E
OP_DATA_END: Final = 0x0F
#: Opcodes the specification defines (others are skipped by generic readers).
KNOWN_OPCODES: Final = frozenset(range(0x01, 0x10))
#: Length of the footer record, opcode and length included.
FOOTER_RECORD: Final = 9 + 20

REC: Final = struct.Struct("<BQ").unpack_from  # opcode, body length
_U8: Final = struct.Struct("<B").unpack_from
_U16: Final = struct.Struct("<H").unpack_from
_U32: Final = struct.Struct("<I").unpack_from
_U64: Final = struct.Struct("<Q").unpack_from
_U16U64: Final = struct.Struct("<HQ").unpack_from
_CHUNK_HEAD: Final = struct.Struct("<QQQI").unpack_from
#: For the typed reader's hot path: a schema's id, a channel's ids, a message's head.
U16: Final = _U16
U64: Final = _U64
U16X2: Final = struct.Struct("<HH").unpack_from
MESSAGE_HEAD: Final = struct.Struct("<HIQ").unpack_from  # channel id, sequence, log time


class Corrupt(Exception):
    """A malformed record (the reader converts it to a FileFormatError with the file and
    byte offset)."""


# ------------------------------------------------------------------------- records


class Header(NamedTuple):
    profile: str
    library: str


class Footer(NamedTuple):
    summary_start: int
    summary_offset_start: int
    summary_crc: int


class Schema(NamedTuple):
    id: int
    name: str
    encoding: str
    data: bytes


class Channel(NamedTuple):
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


class Message(NamedTuple):
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


class Chunk(NamedTuple):
    """A chunk's header fields; ``records`` are its (compressed) records."""

    message_start_time: int
    message_end_time: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    records: bytes


class MessageIndex(NamedTuple):
    channel_id: int
    records: tuple[tuple[int, int], ...]  # (log time, offset in the chunk's records)


class ChunkIndex(NamedTuple):
    message_start_time: int
    message_end_time: int
    chunk_start_offset: int
    chunk_length: int
    message_index_offsets: dict[int, int]
    message_index_length: int
    compression: str
    compressed_size: int
    uncompressed_size: int


class Attachment(NamedTuple):
    log_time: int
    create_time: int
    name: str
    media_type: str
    data: bytes
    crc: int


class AttachmentIndex(NamedTuple):
    offset: int
    length: int
    log_time: int
    create_time: int
    data_size: int
    name: str
    media_type: str


class Statistics(NamedTuple):
    message_count: int
    schema_count: int
    channel_count: int
    attachment_count: int
    metadata_count: int
    chunk_count: int
    message_start_time: int
    message_end_time: int
    channel_message_counts: dict[int, int]


class Metadata(NamedTuple):
    name: str
    metadata: dict[str, str]


class MetadataIndex(NamedTuple):
    offset: int
    length: int
    name: str


class SummaryOffset(NamedTuple):
    group_opcode: int
    group_start: int
    group_length: int


class DataEnd(NamedTuple):
    data_section_crc: int


class Unknown(NamedTuple):
    """A record of an opcode the specification does not define (skipped by readers)."""

    opcode: int
    data: bytes


Record = (Header | Footer | Schema | Channel | Message | Chunk | MessageIndex | ChunkIndex
          | Attachment | AttachmentIndex | Statistics | Metadata | MetadataIndex
          | SummaryOffset | DataEnd | Unknown)

# ------------------------------------------------------------------------- parsing


class _Fields:
    """Reads the fields of one record body in order, never past its end."""

    __slots__ = ("buf", "end", "pos")

    def __init__(self, buf: bytes, pos: int, end: int) -> None:
        self.buf, self.pos, self.end = buf, pos, end

    def _take(self, n: int, what: str) -> int:
        start = self.pos
        if start + n > self.end:
            raise Corrupt(f"{what} past the end of its record")
        self.pos = start + n
        return start

    def u8(self) -> int:
        return int(_U8(self.buf, self._take(1, "field"))[0])

    def u16(self) -> int:
        return int(_U16(self.buf, self._take(2, "field"))[0])

    def u32(self) -> int:
        return int(_U32(self.buf, self._take(4, "field"))[0])

    def u64(self) -> int:
        return int(_U64(self.buf, self._take(8, "field"))[0])

    def raw(self, n: int, what: str = "bytes") -> bytes:
        start = self._take(n, what)
        return bytes(self.buf[start:start + n])

    def string(self) -> str:
        n = self.u32()
        try:
            return self.raw(n, "string").decode()
        except UnicodeDecodeError:
            raise Corrupt("string is not UTF-8") from None

    def string_map(self) -> dict[str, str]:
        n = self.u32()
        stop = self._take(n, "map") + n
        inner = _Fields(self.buf, stop - n, stop)
        out: dict[str, str] = {}
        while inner.pos < stop:
            key = inner.string()
            out[key] = inner.string()
        return out

    def u16_u64_map(self) -> dict[int, int]:
        n = self.u32()
        start = self._take(n, "map")
        if n % 10:
            raise Corrupt("map of ids is not a whole number of entries")
        return {k: v for k, v in (_U16U64(self.buf, p) for p in range(start, start + n, 10))}

    def rest(self) -> bytes:
        start, self.pos = self.pos, self.end
        return bytes(self.buf[start:self.end])


def _header(f: _Fields) -> Header:
    return Header(f.string(), f.string())


def _footer(f: _Fields) -> Footer:
    return Footer(f.u64(), f.u64(), f.u32())


def _schema(f: _Fields) -> Schema:
    sid, name, encoding = f.u16(), f.string(), f.string()
    return Schema(sid, name, encoding, f.raw(f.u32(), "schema data"))


def _channel(f: _Fields) -> Channel:
    return Channel(f.u16(), f.u16(), f.string(), f.string(), f.string_map())


def _message(f: _Fields) -> Message:
    return Message(f.u16(), f.u32(), f.u64(), f.u64(), f.rest())


def _chunk(f: _Fields) -> Chunk:
    start, end, size, crc = f.u64(), f.u64(), f.u64(), f.u32()
    compression = f.string()
    return Chunk(start, end, size, crc, compression, f.raw(f.u64(), "chunk records"))


def _message_index(f: _Fields) -> MessageIndex:
    cid, n = f.u16(), f.u32()
    start = f._take(n, "message index")
    if n % 16:
        raise Corrupt("message index is not a whole number of entries")
    pairs = struct.unpack_from(f"<{n // 8}Q", f.buf, start)
    return MessageIndex(cid, tuple(zip(pairs[0::2], pairs[1::2], strict=True)))


def _chunk_index(f: _Fields) -> ChunkIndex:
    return ChunkIndex(f.u64(), f.u64(), f.u64(), f.u64(), f.u16_u64_map(), f.u64(),
                      f.string(), f.u64(), f.u64())


def _attachment(f: _Fields) -> Attachment:
    start = f.pos
    log_time, create_time, name, media_type = f.u64(), f.u64(), f.string(), f.string()
    data = f.raw(f.u64(), "attachment data")
    covered = f.pos
    crc = f.u32()
    if crc != 0 and zlib.crc32(f.buf[start:covered]) != crc:
        raise Corrupt("attachment CRC mismatch")
    return Attachment(log_time, create_time, name, media_type, data, crc)


def _attachment_index(f: _Fields) -> AttachmentIndex:
    return AttachmentIndex(f.u64(), f.u64(), f.u64(), f.u64(), f.u64(), f.string(),
                           f.string())


def _statistics(f: _Fields) -> Statistics:
    return Statistics(f.u64(), f.u16(), f.u32(), f.u32(), f.u32(), f.u32(), f.u64(), f.u64(),
                      f.u16_u64_map())


def _metadata(f: _Fields) -> Metadata:
    return Metadata(f.string(), f.string_map())


def _metadata_index(f: _Fields) -> MetadataIndex:
    return MetadataIndex(f.u64(), f.u64(), f.string())


def _summary_offset(f: _Fields) -> SummaryOffset:
    return SummaryOffset(f.u8(), f.u64(), f.u64())


def _data_end(f: _Fields) -> DataEnd:
    return DataEnd(f.u32())


_PARSERS: Final[dict[int, Callable[[_Fields], Record]]] = {
    OP_HEADER: _header, OP_FOOTER: _footer, OP_SCHEMA: _schema, OP_CHANNEL: _channel,
    OP_MESSAGE: _message, OP_CHUNK: _chunk, OP_MESSAGE_INDEX: _message_index,
    OP_CHUNK_INDEX: _chunk_index, OP_ATTACHMENT: _attachment,
    OP_ATTACHMENT_INDEX: _attachment_index, OP_STATISTICS: _statistics,
    OP_METADATA: _metadata, OP_METADATA_INDEX: _metadata_index,
    OP_SUMMARY_OFFSET: _summary_offset, OP_DATA_END: _data_end,
}

#: The record name of each opcode (as the specification and the conformance suite say).
NAMES: Final[dict[int, str]] = {op: parser.__annotations__["return"]
                                for op, parser in _PARSERS.items()}


def parse(op: int, buf: bytes, body: int, end: int) -> Record:
    """The record of opcode ``op`` whose body is ``buf[body:end]``."""
    parser = _PARSERS.get(op)
    if parser is None:
        return Unknown(op, bytes(buf[body:end]))
    return parser(_Fields(buf, body, end))


def string_at(buf: bytes, pos: int, end: int) -> tuple[str, int]:
    """The string at ``pos`` and the position after it (hot path of the typed reader)."""
    if pos + 4 > end:
        raise Corrupt("string length past the end of its record")
    (n,) = _U32(buf, pos)
    pos += 4
    if pos + n > end:
        raise Corrupt("string past the end of its record")
    try:
        return buf[pos:pos + n].decode(), pos + n
    except UnicodeDecodeError:
        raise Corrupt("string is not UTF-8") from None


def string_map_at(buf: bytes, pos: int, end: int) -> dict[str, str]:
    """The string map at ``pos`` (within ``end``)."""
    return _Fields(buf, pos, end).string_map()


def chunk_head(buf: bytes, body: int, end: int) -> tuple[Chunk, int, int]:
    """A chunk's header (``records`` empty) and where its records lie in ``buf``."""
    if body + 28 > end:
        raise Corrupt("chunk record too short")
    start, stop, size, crc = _CHUNK_HEAD(buf, body)
    compression, pos = string_at(buf, body + 28, end)
    if pos + 8 > end:
        raise Corrupt("chunk header past the end of its record")
    (n,) = _U64(buf, pos)
    pos += 8
    if pos + n > end:
        raise Corrupt("chunk records past the end of its record")
    return Chunk(start, stop, size, crc, compression, b""), pos, pos + n


# ------------------------------------------------------------------------- writing

PACK_RECORD: Final = struct.Struct("<BQ").pack  # opcode, length of the body
#: opcode, length, channel id, sequence, log time, publish time: a message record's head
PACK_MESSAGE: Final = struct.Struct("<BQHIQQ").pack
PACK_ID_U64: Final = struct.Struct("<HQ").pack  # an entry of a map from id to u64


def mcap_string(value: str) -> bytes:
    data = value.encode()
    return struct.pack("<I", len(data)) + data


def mcap_map(values: dict[str, str]) -> bytes:
    body = b"".join(mcap_string(k) + mcap_string(v) for k, v in values.items())
    return struct.pack("<I", len(body)) + body


def record(opcode: int, body: bytes) -> bytes:
    return PACK_RECORD(opcode, len(body)) + body
