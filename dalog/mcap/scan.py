"""Framing: the top-level records of an MCAP stream, read in blocks, in bounded memory.

:class:`Scanner` reads a binary stream from its magic to its end and yields every
complete top-level record as ``(opcode, buf, body, end, offset)``: the body is
``buf[body:end]`` and starts at byte ``offset`` of the file. A chunk is yielded with its
decompressed records instead (``buf[0:size]``; its header is in :attr:`Scanner.chunk`).
It never holds more than a block (1 MiB) or the record being read (bounded by
:mod:`dalog.mcap.limits`) plus one decompressed chunk.

Finished and unfinished files (the footer and the magic after it, at the end of the
stream):

* a **finished** file is read strictly: any damage is a :class:`Damaged` error; its data
  section CRC and summary CRC are checked when written (non-zero); bytes after the final
  magic (an appended recording) are an error;
* an **unfinished** file (a crash, a copy in progress) ends with an incomplete record:
  those trailing bytes are dropped (:attr:`Scanner.trailing`). A damaged record before
  the end (a chunk failing its CRC, an impossible length, an unknown opcode in a
  dalog file) is skipped: the scanner *resynchronises* on the next chunk that is whole
  and passes its CRC (or, in old unchunked files, the next message record on a channel
  defined at top level), and lists the bytes it skipped in :attr:`Scanner.skipped`.
  A crash never leaves the final magic: damage in a file that ends with it (a finished
  file whose footer or summary was hit) is an error too.
"""

from __future__ import annotations

import io
import os
import zlib
from collections.abc import Container, Iterator
from typing import IO, Final

import zstandard

from dalog.mcap import _records as r
from dalog.mcap import limits

try:
    import lz4.frame as _lz4_frame  # type: ignore[import-untyped]
except ImportError:  # pragma: no cover - lz4 comes with mcap's extras
    _lz4_frame = None

#: Bytes read from the stream at a time.
BLOCK: Final = 1 << 20

Top = tuple[int, bytes, int, int, int]


class Damaged(Exception):
    """A malformed file; ``offset`` is the byte where the problem is."""

    def __init__(self, what: str, offset: int | None) -> None:
        super().__init__(what)
        self.what, self.offset = what, offset


class Chunks:
    """Decompresses and checks chunks (one decompressor, reused: creating one costs more
    than decompressing a small chunk)."""

    def __init__(self) -> None:
        self._zstd_decompressor: zstandard.ZstdDecompressor | None = None

    @property
    def _zstd(self) -> zstandard.ZstdDecompressor:
        if self._zstd_decompressor is None:
            self._zstd_decompressor = zstandard.ZstdDecompressor()
        return self._zstd_decompressor

    def decompress(self, compression: str, data: bytes, size: int) -> bytes:
        """A chunk's records: at most ``size`` (its declared size) bytes are decompressed."""
        if size > limits.MAX_CHUNK_BYTES:
            raise r.Corrupt(f"chunk declares {size} uncompressed bytes "
                            f"(limit {limits.MAX_CHUNK_BYTES})")
        if compression == "":
            out = data
        elif compression == "zstd":
            try:
                declared = zstandard.frame_content_size(data)
                if declared >= 0 and declared != size:
                    raise r.Corrupt(f"zstd frame holds {declared} bytes, the chunk says {size}")
                out = self._zstd.stream_reader(data, read_across_frames=True).read(size + 1)
            except (zstandard.ZstdError, MemoryError) as exc:
                raise r.Corrupt(f"zstd: {exc}") from None
        elif compression == "lz4":
            if _lz4_frame is None:  # pragma: no cover
                raise r.Corrupt("lz4 chunk but the lz4 module is not installed")
            try:
                out = _lz4_frame.LZ4FrameDecompressor().decompress(data, max_length=size + 1)
            except (RuntimeError, ValueError, MemoryError) as exc:
                raise r.Corrupt(f"lz4: {exc}") from None
        else:
            raise r.Corrupt(f"unsupported chunk compression {compression!r}")
        if len(out) != size:
            more = "more than " if len(out) > size else ""
            raise r.Corrupt(f"chunk holds {more}{min(len(out), size)} bytes, its header "
                            f"says {size}")
        return out

    def open(self, buf: bytes, body: int, end: int) -> tuple[r.Chunk, bytes]:
        """A chunk record (its records as stored) and its records, decompressed and
        checked (CRC)."""
        head, start, stop = r.chunk_head(buf, body, end)
        stored = buf[start:stop]
        data = self.decompress(head.compression, stored, head.uncompressed_size)
        if head.uncompressed_crc != 0 and zlib.crc32(data) != head.uncompressed_crc:
            raise r.Corrupt("chunk CRC mismatch")
        return head._replace(records=stored), data


def tail_is_footer(stream: IO[bytes]) -> bool | None:
    """Whether a seekable stream ends with a footer and the magic (None: it cannot seek).
    The stream is left where it was."""
    try:
        start = stream.tell()
        end = stream.seek(0, os.SEEK_END)
    except (OSError, AttributeError, io.UnsupportedOperation):
        return None
    try:
        if end - start < 8 + 9 + r.FOOTER_RECORD + 8:
            return False
        stream.seek(end - 8 - r.FOOTER_RECORD)
        tail = stream.read(8 + r.FOOTER_RECORD)
        return tail[-8:] == r.MAGIC and r.REC(tail, 0) == (r.OP_FOOTER, 20)
    finally:
        stream.seek(start)


class Scanner:
    """The top-level records of one stream (see the module doc). Iterate once."""

    def __init__(self, stream: IO[bytes], *, finished: bool | None = None,
                 check_crcs: bool = True) -> None:
        self._stream = stream
        #: True/False when known from the end of a seekable stream; None: a pipe.
        self.finished = finished
        self.check_crcs = check_crcs
        #: Only the opcodes of the specification are valid (set for dalog's own files,
        #: whose writer writes no other): another one is damage, not an extension.
        self.known_only = False
        #: Channel ids on which a top-level message may resynchronise (set by the reader:
        #: the channels of top-level records, as in old unchunked files; never the
        #: channels of chunks, whose messages must not be read outside a valid chunk).
        self.channels: Container[int] = ()
        #: The chunk just yielded (its records as stored).
        self.chunk: r.Chunk | None = None
        #: Bytes at the end of an unfinished file that are no complete record.
        self.trailing = 0
        #: (start, end) byte ranges skipped as damaged.
        self.skipped: list[tuple[int, int]] = []
        #: End of the last complete record, once the stream is exhausted.
        self.end = 0
        self._chunks = Chunks()
        self._buf = b""
        self._pos = 0
        self._base = 0  # file offset of _buf[0]
        self._eof = False
        self._last8 = b""  # the last 8 bytes read from the stream
        self._crc = 0
        self._crc_from = 0  # file offset up to which _crc covers the file
        self._crc_on = check_crcs

    # ---- the buffer

    def _fill(self, need: int) -> bool:
        """Make ``need`` bytes from the current position available; False at the end."""
        avail = len(self._buf) - self._pos
        while avail < need and not self._eof:
            self._advance_crc(self._base + self._pos)
            more = self._stream.read(max(BLOCK, need - avail))
            if not more:
                self._eof = True
                break
            self._last8 = (self._last8 + more)[-8:]
            self._buf = self._buf[self._pos:] + more
            self._base += self._pos
            self._pos = 0
            avail = len(self._buf)
        return avail >= need

    def _advance_crc(self, upto: int) -> None:
        """Extend the running CRC over the file's bytes up to offset ``upto``."""
        if self._crc_on and upto > self._crc_from:
            view = memoryview(self._buf)[self._crc_from - self._base:upto - self._base]
            self._crc = zlib.crc32(view, self._crc)
            self._crc_from = upto

    # ---- records

    def __iter__(self) -> Iterator[Top]:
        if not self._fill(8) or self._buf[:8] != r.MAGIC:
            self._bad_magic()
        self._pos = 8
        rec, known, limit = r.REC, r.KNOWN_OPCODES, limits.MAX_RECORD_BYTES
        op_chunk, op_data_end, op_footer = r.OP_CHUNK, r.OP_DATA_END, r.OP_FOOTER
        while True:
            buf, pos = self._buf, self._pos
            if pos + 9 > len(buf):  # (the fast path: the whole record is buffered)
                if not self._fill(9):
                    self._stop(self._base + self._pos)
                    return
                buf, pos = self._buf, self._pos
            at = self._base + pos
            op, length = rec(buf, pos)
            if length > limit or (self.known_only and op not in known):
                if op in known and length <= 2**40:
                    what = f"record of {length} bytes (limit {limit})"
                else:
                    what = f"no record (opcode {op:#04x}, length {length})"
                if self._resync(at, what):
                    continue
                return
            end = pos + 9 + length
            if end > len(buf):
                if not self._fill(9 + length):
                    if self._resync(at, "record extends past the end of the file"):
                        continue
                    return
                buf, pos = self._buf, self._pos
                end = pos + 9 + length
            if op == op_chunk:
                try:
                    self.chunk, data = self._chunks.open(buf, pos + 9, end)
                except r.Corrupt as exc:
                    if self._resync(at, f"bad chunk: {exc}"):
                        continue
                    return
                self._pos = end
                yield op, data, 0, len(data), at
                continue
            if op == op_data_end:
                self._data_end(buf, pos + 9, end, at)
            elif op == op_footer:
                self._footer(buf, pos + 9, end, at)
            self._pos = end
            yield op, buf, pos + 9, end, at
            if op == op_footer:
                self._after_footer(self._base + self._pos)
                return

    def _bad_magic(self) -> None:
        n = len(self._buf)
        if n == 0:
            raise Damaged("empty file, not an MCAP recording", None)
        if n < 8 and r.MAGIC.startswith(self._buf):
            raise Damaged(f"only {n} bytes, not a complete MCAP recording", None)
        raise Damaged("not an MCAP file (bad magic)", 0)

    def _ends_with_magic(self) -> bool:
        """A file that ends with the magic (beyond the leading one) was finished: a crash
        never ends there, so damage before it is an error, not an unfinished tail."""
        return self._last8 == r.MAGIC and self._base + len(self._buf) > 8

    def _stop(self, at: int) -> None:
        """The stream ended at ``at`` without a footer."""
        if self.finished or self._ends_with_magic():
            raise Damaged("the file ends without a valid footer", at)
        self.finished = False
        self.trailing, self.end = len(self._buf) - self._pos, at

    def _resync(self, at: int, what: str) -> bool:
        """Skip damage at ``at``: True when a valid record follows (reading goes on from
        it), False when none does (the rest is trailing bytes). Finished files: error."""
        if self.finished:
            raise Damaged(what, at)
        self._crc_on = False  # the CRCs cannot hold any more
        self._pos += 1
        while True:
            buf = self._buf
            hits = [h for h in (buf.find(b"\x06", self._pos),
                                buf.find(b"\x05", self._pos) if self.channels else -1)
                    if h >= 0]
            if not hits:  # nothing in the buffer: read on (or the end: trailing bytes)
                self._pos = len(buf)
                if not self._fill(1):
                    if self._ends_with_magic():
                        raise Damaged(f"{what} (in a finished file)", at)
                    self.finished = False
                    self.end = at
                    self.trailing = self._base + len(self._buf) - at
                    return False
                continue
            self._pos = min(hits)
            if self._valid_here():
                self.skipped.append((at, self._base + self._pos))
                return True
            self._pos += 1

    def _valid_here(self) -> bool:
        """Whether a whole valid chunk (or a top-level message on a known channel, in a
        file without chunks) starts at the current position."""
        if not self._fill(9 + 22):
            return False
        op, length = r.REC(self._buf, self._pos)
        if not 22 <= length <= limits.MAX_RECORD_BYTES or not self._fill(9 + length):
            return False
        buf, body, end = self._buf, self._pos + 9, self._pos + 9 + length
        if op == r.OP_CHUNK:
            try:
                _, _, stop = r.chunk_head(buf, body, end)
                if stop != end:
                    return False
                self._chunks.open(buf, body, end)
            except r.Corrupt:
                return False
            return True
        channel = int.from_bytes(buf[body:body + 2], "little")
        return channel in self.channels and buf[body + 22:body + 31] == b'{"kind":"'

    # ---- the end of the data and the summary

    @staticmethod
    def _parse(op: int, buf: bytes, body: int, end: int, at: int) -> r.Record:
        try:
            return r.parse(op, buf, body, end)
        except r.Corrupt as exc:
            raise Damaged(f"bad {r.NAMES[op]}: {exc}", at) from None

    def _data_end(self, buf: bytes, body: int, end: int, at: int) -> None:
        self._advance_crc(at)
        record = self._parse(r.OP_DATA_END, buf, body, end, at)
        assert isinstance(record, r.DataEnd)
        if self._crc_on and record.data_section_crc not in (0, self._crc):
            raise Damaged("data section CRC mismatch (the file was changed after it was "
                          "written)", at)
        self._crc, self._crc_from = 0, self._base + end  # the summary's CRC starts here

    def _footer(self, buf: bytes, body: int, end: int, at: int) -> None:
        if self.skipped:
            start, stop = self.skipped[0]
            raise Damaged(f"damaged bytes {start}-{stop} in a finished file", start)
        record = self._parse(r.OP_FOOTER, buf, body, end, at)
        assert isinstance(record, r.Footer)
        self._advance_crc(self._base + body + 16)
        if self._crc_on and record.summary_crc not in (0, self._crc):
            raise Damaged("summary CRC mismatch (the file was changed after it was "
                          "written)", at)

    def _after_footer(self, at: int) -> None:
        """Exactly the magic must follow the footer, and nothing after it."""
        if not self._fill(8) or self._buf[self._pos:self._pos + 8] != r.MAGIC:
            rest = self._buf[self._pos:]
            if not self.finished and self._eof and r.MAGIC.startswith(rest):
                # a copy cut in the final magic: every record is there, but unfinished
                self.finished, self.trailing, self.end = False, len(rest), at
                return
            raise Damaged("no magic after the footer", at)
        self._pos += 8
        extra = 0
        while self._fill(1):
            extra += len(self._buf) - self._pos
            self._pos = len(self._buf)
        if extra:
            raise Damaged(f"{extra} bytes after the end of the recording (appended data?)",
                          at + 8)
        self.finished = True
        self.end = at + 8
