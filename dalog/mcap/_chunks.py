"""dalog's MCAP writer: chunks with message indexes, the summary and footer on finish.

The bytes are those of mcap's ``Writer(stream, chunk_size=..., compression=ZSTD,
index_types=IndexType.ALL, enable_data_crcs=True)`` for the same calls (``start``,
``register_schema``, ``register_channel``, ``add_message``, ``add_metadata``, ``flush``
to end a chunk early, ``finish``): tests/mcap/test_mcap_bulk_writer.py compares them byte for
byte. They are built with :mod:`struct` into one bytearray per chunk instead of a record
object and a BytesIO per field, which makes writing 2.2x faster (``benchmarks/bench_io.py``).

As mcap's: a chunk is finished once its records exceed ``chunk_size`` (a chunk holds at
least one message; schema and channel records wait in it for the next message); each
chunk is followed by one message index per channel in the order of their first message
in it; its CRC is of the uncompressed records; the data section CRC covers every byte
before the data end; the summary repeats the schemas and channels, then the statistics,
the chunk indexes, an empty attachment index group, the metadata indexes, and one summary
offset per group; the footer's CRC covers the summary and the footer up to the CRC.
Offsets count from the stream position at the start.

Two ways of ending chunks:

* bulk (:meth:`ChunkWriter.add_message` past ``chunk_size``): the chunk is compressed
  (zstd and its CRC release the GIL) on a worker thread while the next one is built;
* live (:meth:`ChunkWriter.flush`, once per group of messages): the chunk, its message
  indexes and any metadata record written after it go out in one ``write`` and are
  flushed. Until it returns, the writer's state is as before the group (so a failed write
  can be undone by truncating the file to :attr:`ChunkWriter.pos`).

The chunk indexes wait for the summary in memory up to :data:`SPILL_AFTER` bytes and in
an anonymous temporary file beyond, so a writer's memory stays bounded whatever the
number of chunks (a live session of a million turns has three million).
"""

from __future__ import annotations

import io
import os
import struct
import tempfile
import zlib
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import IO, Final, NamedTuple

import zstandard

from dalog.mcap import _records as r
from dalog.run.signals import deferred

_ZSTD: Final = r.mcap_string("zstd")
_NONE: Final = r.mcap_string("")
#: Bytes of chunk indexes kept in memory before they go to a temporary file.
SPILL_AFTER: Final = 4 * 1024 * 1024


def _compress_chunk(data: bytearray) -> tuple[bytes, int]:
    """The zstd frame of a chunk's records (as ``zstandard.compress``, level 3, content
    size in the frame) and their CRC. Both release the GIL: this runs on the worker."""
    return zstandard.ZstdCompressor(level=3).compress(data), zlib.crc32(data)


_POOL: ThreadPoolExecutor | None = None
_POOL_PID = 0


def _submit(fn: Callable[[bytearray], tuple[bytes, int]], data: bytearray
            ) -> Future[tuple[bytes, int]] | None:
    """Run ``fn(data)`` on the one worker thread of this process (a new one after a fork);
    None if it cannot take work (interpreter shutting down): the caller runs it."""
    global _POOL, _POOL_PID
    if _POOL is None or os.getpid() != _POOL_PID:
        _POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="dalog-zstd")
        _POOL_PID = os.getpid()
    try:
        return _POOL.submit(fn, data)
    except RuntimeError:
        return None


def _writing_all(stream: io.RawIOBase) -> Callable[[bytes], None]:
    """A write to a raw stream that loops until every byte is written."""

    def write_all(data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = stream.write(view)
            if n is None:  # pragma: no cover - a non-blocking stream: not dalog's
                raise BlockingIOError("the stream would block")
            view = view[n:]

    return write_all


class Spill:
    """Bytes appended in order: in memory up to ``limit``, in a temporary file beyond."""

    def __init__(self, limit: int = SPILL_AFTER) -> None:
        self.limit = limit
        self.length = 0
        self._mem = bytearray()
        self._file: IO[bytes] | None = None

    def append(self, data: bytes) -> None:
        self._mem += data
        self.length += len(data)
        if len(self._mem) > self.limit:
            if self._file is None:
                self._file = tempfile.TemporaryFile(prefix="dalog-index-")  # noqa: SIM115
            self._file.write(self._mem)
            self._mem = bytearray()

    def pieces(self) -> Iterator[bytes]:
        """Everything appended, in order, a block at a time."""
        if self._file is not None:
            self._file.seek(0)
            while block := self._file.read(1 << 20):
                yield block
        yield bytes(self._mem)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


class State(NamedTuple):
    """What :meth:`ChunkWriter.state` saves (for undoing a failed live group)."""

    pos: int
    crc: int
    schemas: int
    channels: int


class ChunkWriter:
    """Writes an MCAP file of chunks (see the module doc)."""

    def __init__(self, stream: IO[bytes], chunk_size: int, profile: str, library: str,
                 *, threaded: bool = True, live: bool = False,
                 live_compression: str = "zstd") -> None:
        self._buffered: io.BufferedWriter | None = None
        self._out: Callable[[bytes], object] = stream.write
        if isinstance(stream, io.RawIOBase):  # a raw stream may write partially
            if live:  # no buffer: a failed write leaves nothing behind to be written later
                self._out = _writing_all(stream)
            else:  # as mcap's Writer
                self._buffered = io.BufferedWriter(stream)
                stream = self._buffered
                self._out = stream.write
        self._stream = stream
        try:
            self.pos = stream.tell()
        except (OSError, AttributeError):  # a pipe: offsets from where it is written
            self.pos = 0
        self.chunk_size = chunk_size
        self._threaded = threaded
        self._compressor = zstandard.ZstdCompressor(level=3)
        self._live_zstd = live_compression == "zstd"
        self._pending: list[tuple[int, dict[int, list[int]], Future[tuple[bytes, int]]]] = []
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._chunk_indexes = Spill()
        self._chunk_count = 0
        self._metadata_indexes: list[bytes] = []
        self._channel_counts: dict[int, int] = {}
        self._message_count = 0
        self._start_time = 0
        self._end_time = 0
        self._crc = 0
        # the chunk being built: its records, and per channel the log time and the offset
        # in the chunk of each message (its message index, flat). RecordingWriter.write
        # appends its messages to them itself, as add_message does (entries first, then
        # the record: a KeyboardInterrupt between the two is undone by _repair).
        self.chunk = bytearray()
        self.index: dict[int, list[int]] = {}
        self.last_channel = 0
        self._write(r.MAGIC + r.record(r.OP_HEADER, r.mcap_string(profile)
                                      + r.mcap_string(library)))

    def _write(self, data: bytes) -> None:
        self._out(data)
        self._crc = zlib.crc32(data, self._crc)
        self.pos += len(data)

    def state(self) -> State:
        return State(self.pos, self._crc, len(self._schemas), len(self._channels))

    def restore(self, saved: State) -> None:
        """Back to a saved state (after a failed live group; the caller truncates)."""
        self.pos, self._crc = saved.pos, saved.crc
        del self._schemas[saved.schemas:], self._channels[saved.channels:]
        self.chunk = bytearray()
        self.index = {}

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema_id = len(self._schemas) + 1
        record = r.record(r.OP_SCHEMA, struct.pack("<H", schema_id) + r.mcap_string(name)
                          + r.mcap_string(encoding) + struct.pack("<I", len(data)) + data)
        self._schemas.append(record)
        self._add_record(record)
        return schema_id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        channel_id = len(self._channels) + 1
        record = r.record(r.OP_CHANNEL, struct.pack("<HH", channel_id, schema_id)
                          + r.mcap_string(topic) + r.mcap_string(message_encoding)
                          + r.mcap_map({}))
        self._channels.append(record)
        self._add_record(record)
        return channel_id

    def _add_record(self, record: bytes) -> None:
        self.chunk += record
        if len(self.chunk) > self.chunk_size:
            self.end_chunk()

    def add_message(self, channel_id: int, log_time: int, data: bytes, sequence: int,
                    publish_time: int | None = None) -> None:
        """A message with publish time = log time unless given (the caller checked the
        field ranges)."""
        chunk = self.chunk
        rec = r.PACK_MESSAGE(r.OP_MESSAGE, 22 + len(data), channel_id, sequence, log_time,
                             log_time if publish_time is None else publish_time) + data
        entries = self.index.get(channel_id)
        if entries is None:
            entries = self.index[channel_id] = []
        self.last_channel = channel_id
        entries += (log_time, len(chunk))
        chunk += rec
        if len(chunk) > self.chunk_size:
            self.end_chunk()

    def _repair(self) -> None:
        """Drop the index entry of a message whose record a KeyboardInterrupt kept out of
        the chunk (add_message appends the entry first)."""
        entries = self.index.get(self.last_channel)
        if entries and (len(entries) % 2 or entries[-1] >= len(self.chunk)):
            del entries[-2 + len(entries) % 2:]
            if not entries:
                del self.index[self.last_channel]

    def metadata_record(self, name: str, values: dict[str, str]) -> bytes:
        return r.record(r.OP_METADATA, r.mcap_string(name) + r.mcap_map(values))

    def add_metadata(self, name: str, values: dict[str, str]) -> None:
        """A metadata record, written at once (after the chunks closed so far) and
        indexed."""
        with deferred():
            self._drain()
            record = self.metadata_record(name, values)
            self._write(record)
            self._metadata(record, name, self.pos - len(record))

    def _metadata(self, record: bytes, name: str, offset: int) -> None:
        self._metadata_indexes.append(r.record(
            r.OP_METADATA_INDEX, struct.pack("<QQ", offset, len(record)) + r.mcap_string(name)))

    def end_chunk(self, *, last: bool = False) -> None:
        """Close the chunk being built (if it has a message): compressed on the worker
        thread while the next one is built, written when that one is closed (``last``:
        compressed here and written at once, after the one before). No signal cuts this
        (once per chunk): a chunk is never half written nor lost between the lists."""
        with deferred():
            self._repair()
            index = self.index
            if not index:
                return
            data = self.chunk
            job = None if last or not self._threaded else _submit(_compress_chunk, data)
            if job is None:
                job = Future()
                job.set_result(_compress_chunk(data))
            self._pending.append((len(data), index, job))
            self.chunk = bytearray()
            self.index = {}
            self._drain(keep=0 if last else 1)

    def flush(self, metadata: tuple[str, dict[str, str]] | None = None) -> None:
        """End the chunk being built now and write it, its message indexes and the
        ``metadata`` record after it in one write; flush the stream (live groups)."""
        self._drain()
        self._repair()
        if self.index:
            data, index = self.chunk, self.index
            stored = self._compressor.compress(data) if self._live_zstd else bytes(data)
            out, commit = self._chunk_bytes(len(data), index, (stored, zlib.crc32(data)),
                                            zstd=self._live_zstd)
        else:
            out, commit = b"", None
        meta = b"" if metadata is None else self.metadata_record(*metadata)
        blob = out + meta
        self._out(blob)
        self._stream.flush()
        # written: now the state moves on
        self.chunk, self.index = bytearray(), {}
        if commit is not None:
            commit()
        if metadata is not None:
            self._metadata(meta, metadata[0], self.pos + len(out))
        self._crc = zlib.crc32(blob, self._crc)
        self.pos += len(blob)

    def _drain(self, keep: int = 0) -> None:
        """Write the chunks being compressed, oldest first, but the last ``keep``. A chunk
        stays pending until written: a KeyboardInterrupt while waiting loses nothing."""
        pending = self._pending
        while len(pending) > keep:
            size, index, job = pending[0]
            out, commit = self._chunk_bytes(size, index, job.result())
            self._write(out)
            del pending[0]
            commit()

    def _chunk_bytes(self, size: int, index: dict[int, list[int]],
                     compressed_crc: tuple[bytes, int], zstd: bool = True
                     ) -> tuple[bytes, Callable[[], None]]:
        """The chunk record and its message indexes, to be written at :attr:`pos`, and
        what to do once they are (its chunk index for the summary, the statistics)."""
        compressed, crc = compressed_crc
        compression = _ZSTD if zstd else _NONE
        start = min(min(entries[0::2]) for entries in index.values())
        end = max(max(entries[0::2]) for entries in index.values())
        head = (struct.pack("<QQQI", start, end, size, crc) + compression
                + struct.pack("<Q", len(compressed)))
        chunk_start = self.pos
        chunk_record = r.PACK_RECORD(r.OP_CHUNK, len(head) + len(compressed)) + head
        chunk_length = len(chunk_record) + len(compressed)
        indexes_start = chunk_start + chunk_length
        records: list[bytes] = []
        offsets: list[bytes] = []
        length = count = 0
        counts: list[tuple[int, int]] = []
        for channel_id, entries in index.items():
            n = len(entries)
            record = (struct.pack("<BQHI", r.OP_MESSAGE_INDEX, 6 + 8 * n, channel_id, 8 * n)
                      + struct.pack(f"<{n}Q", *entries))
            offsets.append(r.PACK_ID_U64(channel_id, indexes_start + length))
            records.append(record)
            length += len(record)
            counts.append((channel_id, n // 2))
            count += n // 2
        offset_map = b"".join(offsets)
        chunk_index = r.record(r.OP_CHUNK_INDEX, struct.pack(
            "<QQQQI", start, end, chunk_start, chunk_length, len(offset_map)) + offset_map
            + struct.pack("<Q", length) + compression
            + struct.pack("<QQ", len(compressed), size))

        def commit() -> None:
            self._chunk_indexes.append(chunk_index)
            self._chunk_count += 1
            for channel_id, n in counts:
                self._channel_counts[channel_id] = self._channel_counts.get(channel_id, 0) + n
            first = self._message_count == 0
            self._start_time = start if first else min(self._start_time, start)
            self._end_time = max(self._end_time, end)
            self._message_count += count

        return chunk_record + compressed + b"".join(records), commit

    def finish(self) -> None:
        """The last chunk, the data end, the summary, its offsets, the footer; flushed."""
        self.end_chunk(last=True)
        self._drain()
        self._write(r.record(r.OP_DATA_END, struct.pack("<I", self._crc)))
        counts = b"".join(r.PACK_ID_U64(c, n) for c, n in self._channel_counts.items())
        statistics = r.record(r.OP_STATISTICS, struct.pack(
            "<QHIIIIQQI", self._message_count, len(self._schemas), len(self._channels), 0,
            len(self._metadata_indexes), self._chunk_count, self._start_time,
            self._end_time, len(counts)) + counts)
        summary_start = self.pos
        self._crc = 0
        offsets: list[bytes] = []
        for opcode, pieces in (
                (r.OP_SCHEMA, iter(self._schemas)), (r.OP_CHANNEL, iter(self._channels)),
                (r.OP_STATISTICS, iter([statistics])),
                (r.OP_CHUNK_INDEX, self._chunk_indexes.pieces()),
                (r.OP_ATTACHMENT_INDEX, iter([])),
                (r.OP_METADATA_INDEX, iter(self._metadata_indexes))):
            group_start = self.pos
            for piece in pieces:
                self._write(piece)
            offsets.append(r.record(r.OP_SUMMARY_OFFSET, struct.pack(
                "<BQQ", opcode, group_start, self.pos - group_start)))
        summary_offset_start = self.pos
        self._write(b"".join(offsets))
        footer = struct.pack("<BQQQ", r.OP_FOOTER, 20, summary_start, summary_offset_start)
        self._write(footer)
        self._write(struct.pack("<I", self._crc) + r.MAGIC)
        self._stream.flush()
        self._chunk_indexes.close()
        if self._buffered is not None:
            self._buffered.detach()  # the caller's stream stays open
