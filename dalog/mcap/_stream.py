"""The generic record layer: every record of any MCAP file, in file order.

:func:`iter_records` is what any MCAP tool's streaming reader yields: the header, the
schemas, channels, messages, attachments, metadata, the records inside each chunk in
place of the chunk (or the chunk itself, or both), the message indexes, the data end,
the summary (schemas, channels, statistics, chunk/attachment/metadata indexes, summary
offsets) and the footer, each as a :mod:`dalog.mcap._records` tuple with the
specification's fields. It passes the MCAP conformance suite
(``tests/mcap/test_mcap_conformance.py``). dalog's typed reader (:mod:`dalog.mcap._reader`)
reads the same framing (:class:`dalog.mcap.scan.Scanner`) without building these tuples.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Literal

from dalog.errors import FileFormatError
from dalog.mcap import _records as r
from dalog.mcap._source import Source, name_of, opened
from dalog.mcap.scan import Damaged, Scanner, tail_is_footer

Chunks = Literal["expand", "emit", "both"]


def iter_records(source: Source, *, chunks: Chunks = "expand") -> Iterator[r.Record]:
    """Every record of an MCAP file in file order (see the module doc).

    ``chunks``: ``"expand"`` yields a chunk's records in its place, ``"emit"`` the
    :class:`~dalog.mcap._records.Chunk` itself (its ``records`` compressed as stored; they
    were decompressed and CRC-checked), ``"both"`` the chunk, then its records. Damage is a
    :class:`~dalog.errors.FileFormatError` naming the file and byte offset; an unfinished
    file ends after its last complete record.
    """
    name = name_of(source)
    with opened(source) as stream:
        scanner = Scanner(stream, finished=tail_is_footer(stream))
        try:
            yield from _records(scanner, chunks)
        except Damaged as exc:
            where = f"byte {exc.offset}: " if exc.offset is not None else ""
            raise FileFormatError(f"{name}: {where}{exc.what}") from None
        except r.Corrupt as exc:
            raise FileFormatError(f"{name}: {exc}") from None


def _records(scanner: Scanner, chunks: Chunks) -> Iterator[r.Record]:
    for op, buf, body, end, at in scanner:
        if op != r.OP_CHUNK:
            try:
                yield r.parse(op, buf, body, end)
            except r.Corrupt as exc:
                raise Damaged(f"bad {r.NAMES.get(op, 'record')}: {exc}", at) from None
            continue
        if chunks != "expand":
            assert scanner.chunk is not None
            yield scanner.chunk
        if chunks != "emit":
            yield from _chunk_records(buf, end, at)


def _chunk_records(data: bytes, stop: int, chunk_at: int) -> Iterator[r.Record]:
    pos = 0
    while pos < stop:
        if pos + 9 > stop:
            raise Damaged(f"truncated record at byte {pos} of the chunk", chunk_at)
        op, length = r.REC(data, pos)
        end = pos + 9 + length
        if end > stop:
            raise Damaged(f"record at byte {pos} of the chunk extends past it", chunk_at)
        try:
            yield r.parse(op, data, pos + 9, end)
        except r.Corrupt as exc:
            raise Damaged(f"bad {r.NAMES.get(op, 'record')} at byte {pos} of the chunk: "
                          f"{exc}", chunk_at) from None
        pos = end
