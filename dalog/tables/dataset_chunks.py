"""Recordings read into a dataset's chunk files (:mod:`dalog.tables.dataset`'s writing side).

A :class:`Chunk` is one task: a few recordings (:data:`CHUNK_FILES`, about
:data:`CHUNK_BYTES`) read one after the other, only the tables asked for decoded, into
one parquet file per table (:func:`read_chunk`); :func:`write_parts` runs the chunks on an
executor and writes their files in input order, so the bytes never depend on the
workers. A recording is read as a stream, its rows spilled every
:data:`dalog.tables.export.SPILL_EVENTS` events into row groups of about :data:`ROW_GROUP_BYTES`.
"""

from __future__ import annotations

import gc
import io
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Final, NamedTuple

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from dalog import events as ev
from dalog.errors import DatasetError, FileFormatError
from dalog.mcap import RawMessage, Recording
from dalog.run.fsio import sha256_of
from dalog.run.parallel import Executor, Processes, Serial
from dalog.tables import export as ex
from dalog.tables.tasks import run

#: The stored tables (``q_values`` is derived from ``q_snapshot`` on reading).
STORED: Final[tuple[str, ...]] = (*ex.EVENT_KINDS, "sessions")
#: At most this many recordings, and about this many bytes of them, per chunk (task).
CHUNK_FILES: Final = 32
CHUNK_BYTES: Final = 8 << 20
#: About this many bytes of arrow per parquet row group of a table.
ROW_GROUP_BYTES: Final = 4 << 20

_TOPIC_OF: Final = {ev.kind_of(t): topic for t, topic in ev.TOPICS.items()}


class Source(NamedTuple):
    """One recording to read: its path, its key in the tables, its size and SHA-256
    (None: computed by the reader, from the bytes it reads)."""

    path: str
    file: str
    bytes: int
    sha256: str | None = None


class Chunk(NamedTuple):
    """A task: recordings read together into one parquet file per table."""

    sources: tuple[Source, ...]
    tables: tuple[str, ...]
    #: the folder the task writes its files into (None: it returns their bytes)
    out: str | None = None
    number: int = 0
    sync: bool = False


# --------------------------------------------------------------------------- reading


def source_of(path: Path, file: str | None = None, *, hashed: bool = True) -> Source:
    """A recording to read (checked to exist and to be a file), ``hashed`` now or by its
    reader."""
    if not path.exists():
        raise FileFormatError(f"{path}: no such file")
    if path.is_dir():
        raise FileFormatError(f"{path}: is a directory, not a recording")
    return Source(str(path), file or path.name, path.stat().st_size,
                  sha256_of(path) if hashed else None)


@contextmanager
def _gc_paused() -> Iterator[None]:
    """No cyclic GC while tables are built: their many small, acyclic objects would be
    traversed again by every full collection (reference counting frees them)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def add_recording(build: ex.TableBuilder, source: Source, tables: Sequence[str]) -> None:
    """Add one recording to ``build`` (only the messages ``tables`` need are decoded), read
    as a stream: hashed first, then read, then checked to be unchanged (size and mtime)."""
    path = Path(source.path)
    try:
        before = path.stat()
        sha = sha256_of(path)
    except OSError as exc:
        raise FileFormatError(f"{source.path}: cannot read: {exc.strerror or exc}") from None
    if source.sha256 is not None and sha != source.sha256:
        raise DatasetError(f"{source.path}: changed while being read")
    rec = Recording(source.path)
    need = set(tables) | {"sessions", "session_start"}
    skip = {topic for kind, topic in _TOPIC_OF.items() if kind not in need
            and not (kind == "q_snapshot" and "q_values" in need)}
    info = ex.FileInfo(source.path, sha, source.bytes, rec.finished)
    starts = build.starts
    build.add(((m.event, m.log_time_ns) for m in rec.messages_skipping(skip)
               if not isinstance(m, RawMessage)), file=source.file, source=info)
    after = path.stat()
    if (after.st_size, after.st_mtime_ns) != (before.st_size, before.st_mtime_ns):
        raise DatasetError(f"{source.path}: changed while being read")
    if build.starts == starts:
        raise FileFormatError(f"{source.path}: no session start (not a dalog recording, or "
                              "cut before its first message)")


class _Parts:
    """One parquet file per table (to ``folder/<table>/<name>`` or, without a folder, to
    memory), written from the builder's spills: buffered as arrow until about
    :data:`ROW_GROUP_BYTES`, then one row group (a writer keeps every row group's metadata
    until closed: many small ones would grow with the recording's length)."""

    def __init__(self, tables: Sequence[str], folder: str | None, name: str,
                 sync: bool) -> None:
        self.tables, self.folder, self.name, self.sync = tables, folder, name, sync
        self.writers: dict[str, pq.ParquetWriter] = {}
        self.sinks: dict[str, IO[bytes]] = {}
        self.buffered: dict[str, list[pa.Table]] = {t: [] for t in tables}

    def write(self, frames: Mapping[str, pl.DataFrame], *, last: bool = False) -> None:
        for table, df in frames.items():
            if table not in self.tables or (df.height == 0 and not last):
                continue
            self.buffered[table].append(df.to_arrow())
            if last or sum(t.nbytes for t in self.buffered[table]) >= ROW_GROUP_BYTES:
                self._flush(table)

    def _flush(self, table: str) -> None:
        parts = self.buffered[table]
        arrow = pa.concat_tables(parts) if len(parts) > 1 else parts[0]
        self.buffered[table] = []
        if table not in self.writers:
            sink: IO[bytes] = (io.BytesIO() if self.folder is None else
                               (Path(self.folder) / table / self.name).open("wb"))
            self.sinks[table] = sink
            self.writers[table] = pq.ParquetWriter(sink, arrow.schema, compression="zstd")
        elif arrow.num_rows == 0:
            return
        self.writers[table].write_table(arrow)

    def close(self) -> dict[str, bytes]:
        out = {}
        for table, writer in self.writers.items():
            writer.close()
            sink = self.sinks[table]
            if isinstance(sink, io.BytesIO):
                out[table] = sink.getvalue()
                continue
            sink.flush()
            if self.sync:
                os.fsync(sink.fileno())
            sink.close()
        return out


def read_chunk(chunk: Chunk) -> dict[str, bytes]:
    """Read ``chunk``'s recordings into one parquet file per table of ``chunk.tables``,
    a row group per :data:`dalog.tables.export.SPILL_EVENTS` events (memory bounded whatever the
    recordings' length): written into ``chunk.out`` (and then nothing is returned), or
    returned as bytes (a worker task of a cluster)."""
    parts = _Parts(chunk.tables, chunk.out, f"{chunk.number:06d}.parquet", chunk.sync)
    build = ex.TableBuilder(parts.write)
    with _gc_paused():
        for s in chunk.sources:
            add_recording(build, s, chunk.tables)
        parts.write(build.frames(chunk.tables), last=True)
    return parts.close()


def chunks(sources: Sequence[Source], tables: Sequence[str] = STORED, *,
           files: int = CHUNK_FILES) -> list[Chunk]:
    """``sources`` in input order, cut into tasks of at most ``files`` files and about
    :data:`CHUNK_BYTES` bytes."""
    out: list[Chunk] = []
    cur: list[Source] = []
    size = 0
    for s in sources:
        if cur and (len(cur) >= files or size + s.bytes > CHUNK_BYTES):
            out.append(Chunk(tuple(cur), tuple(tables)))
            cur, size = [], 0
        cur.append(s)
        size += s.bytes
    if cur:
        out.append(Chunk(tuple(cur), tuple(tables)))
    return out


def write_parts(folder: Path, work: Sequence[Chunk], executor: Executor | None = None,
                advance: Callable[[int], None] | None = None, *, sync: bool = False) -> None:
    """Read ``work`` (on ``executor``) into ``folder/<table>/<chunk>.parquet`` (``sync``:
    each file fsynced). Local workers write their files themselves; a cluster's return
    them."""
    for name in work[0].tables if work else ():
        (folder / name).mkdir(parents=True, exist_ok=True)
    here = str(folder) if executor is None or isinstance(executor, Processes | Serial) \
        else None
    tasks = [c._replace(out=here, number=i, sync=sync) for i, c in enumerate(work)]
    sizes = [len(c.sources) for c in work]
    for i, parts in enumerate(run(read_chunk, tasks, executor, advance=advance, sizes=sizes)):
        for name, data in parts.items():
            path = folder / name / f"{i:06d}.parquet"
            if sync:
                _write_synced(path, data)
            else:
                path.write_bytes(data)


def _write_synced(path: Path, data: bytes) -> None:
    with path.open("wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def fsync_dir(path: Path) -> None:
    """fsync a folder (its entries: a rename into it)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
