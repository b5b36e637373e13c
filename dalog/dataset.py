"""A session dataset: many recordings as one partitioned parquet dataset.

``dalog export --dataset DIR`` writes and appends to it; ``dalog table --from DIR``,
:func:`dalog.load` and :mod:`dalog.analysis` read it as polars lazy queries. Decisions
(also in ``docs/DATA.md``):

* **Layout.** ``DIR/dalog-dataset.json`` marks the folder (format and version).
  ``DIR/parts/<part>/<table>/<chunk>.parquet``: one part per export that added
  recordings, one folder per table (every event kind and ``sessions``, with the fixed
  schemas of :data:`dalog.export.SCHEMAS`), one file per chunk of recordings. The tidy
  ``q_values`` is not stored: reading derives it from ``q_snapshot``.
* **Identity.** A recording's file name is its key (``file`` in every table) and its
  SHA-256 its content. A file whose content is already in the dataset is skipped, so
  re-exporting changes nothing; a file named like one in the dataset but with another
  content (changed since its export, or another recording of the same name) is refused
  with one line, and so is a folder that is not a dataset (an empty or new folder
  becomes one).
* **Atomic appends.** Every check is made before anything is written. The new part is
  written under ``DIR/.incoming-<part>`` and renamed to ``DIR/parts/<part>`` in one step
  (after an fsync of its files), so an interrupted export leaves the dataset as it was
  (its leftover ``.incoming-*`` folder is removed by the next export) or complete. One
  export at a time: a second one is refused while ``DIR/.lock`` is held.
* **Determinism.** Recordings are chunked by count and size (:data:`CHUNK_FILES`,
  :data:`CHUNK_BYTES`), not by workers, and chunks are written in input order, so the
  dataset is byte-identical whatever ``--jobs`` or ``--cluster``.
"""

from __future__ import annotations

import fcntl
import gc
import hashlib
import io
import os
import shutil
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Final, NamedTuple

import msgspec
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from dalog import events as ev
from dalog import export as ex
from dalog import fsio
from dalog.errors import DatasetError, FileFormatError, ParameterError
from dalog.mcap import RawMessage, Recording
from dalog.parallel import Executor, Processes, Serial
from dalog.tasks import run

MARKER: Final = "dalog-dataset.json"
FORMAT: Final = "dalog-dataset"
VERSION: Final = 1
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


class ExportSummary(NamedTuple):
    """What :func:`append` did."""

    root: Path
    added: tuple[str, ...]
    skipped: tuple[str, ...]
    part: str | None


# --------------------------------------------------------------------------- reading


def sha256_of(path: Path) -> str:
    with path.open("rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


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
    a row group per :data:`dalog.export.SPILL_EVENTS` events (memory bounded whatever the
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


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


# --------------------------------------------------------------------------- the dataset


class Dataset:
    """A dataset folder opened for reading (see the module docstring)."""

    def __init__(self, root: Path) -> None:
        self.root = root

    @property
    def parts(self) -> list[Path]:
        """The committed parts, oldest first."""
        folder = self.root / "parts"
        return sorted(p for p in folder.iterdir() if p.is_dir()) if folder.is_dir() else []

    def files(self, table: str) -> list[Path]:
        """The parquet files of one stored table, in part and chunk order."""
        return [f for part in self.parts for f in sorted((part / table).glob("*.parquet"))]

    def scan(self, table: str) -> pl.LazyFrame:
        """One table as a lazy frame with its fixed schema (``q_values`` derived)."""
        if table == "q_values":
            return ex.q_values(self.scan("q_snapshot"))
        if table not in STORED:
            raise ParameterError(f"no table '{table}' (tables: {', '.join(ex.TABLE_NAMES)})")
        files = self.files(table)
        schema = ex.SCHEMAS[table]
        if not files:
            return pl.LazyFrame(schema=schema)
        return pl.scan_parquet(files, schema=schema)

    def stream(self, table: str, rows: int = 2048) -> Iterator[pl.DataFrame]:
        """One table a part at a time (at most ``rows`` stored rows each; at least one
        part, perhaps empty; ``q_values`` derived part by part): memory bounded by a part
        whatever the table's size."""
        if table == "q_values":
            for part in self.stream("q_snapshot", max(1, rows // 16)):
                yield ex.q_values(part.lazy()).collect()
            return
        schema = ex.SCHEMAS[table]
        empty = True
        for f in self.files(table):
            # pre_buffer (pyarrow's default) would keep every column chunk it has read
            # until the file is closed: the whole file, 83 MB of a million decisions
            for batch in pq.ParquetFile(f, pre_buffer=False).iter_batches(
                    batch_size=rows, use_threads=False):
                df = pl.from_arrow(batch)
                assert isinstance(df, pl.DataFrame)
                empty = False
                yield df.cast(dict(schema))  # type: ignore[arg-type]
        if empty:
            yield pl.DataFrame(schema=schema)

    def tables(self) -> dict[str, pl.LazyFrame]:
        """Every table (:data:`dalog.export.TABLE_NAMES`) as a lazy frame."""
        return {name: self.scan(name) for name in ex.TABLE_NAMES}

    def batches(self, sessions: int = 1024) -> Iterator[dict[str, pl.LazyFrame]]:
        """The tables of about ``sessions`` sessions at a time (whole chunks, in order):
        every batch holds all the events of its sessions, so a per-session analysis of
        the dataset is that of its batches, in memory bounded by a batch."""
        names = [(part, f.name) for part in self.parts
                 for f in sorted((part / "sessions").glob("*.parquet"))]
        step = max(1, sessions // CHUNK_FILES)
        for i in range(0, len(names), step):
            group = names[i:i + step]
            tables = {t: pl.scan_parquet([part / t / name for part, name in group],
                                         schema=ex.SCHEMAS[t]) for t in STORED}
            tables["q_values"] = ex.q_values(tables["q_snapshot"])
            yield tables

    def index(self) -> dict[str, tuple[str, str]]:
        """file -> (sha256, path) of every recording in the dataset."""
        df = self.scan("sessions").select("file", "sha256", "path").collect()
        return {f: (h, p) for f, h, p in df.iter_rows()}


def is_dataset(root: Path) -> bool:
    return (root / MARKER).is_file()


def open_dataset(root: str | Path) -> Dataset:
    """The dataset at ``root``; DatasetError (one line) if the folder is not one."""
    path = Path(root)
    if not path.exists():
        raise DatasetError(f"{path}: no such dataset folder")
    if not is_dataset(path):
        raise DatasetError(f"{path}: not a dalog dataset (no {MARKER}; datasets are "
                           "written by 'dalog export FILES --dataset DIR')")
    try:
        marker = msgspec.json.decode((path / MARKER).read_bytes())
    except (OSError, msgspec.DecodeError) as exc:
        raise DatasetError(f"{path / MARKER}: unreadable: {exc}") from None
    if not isinstance(marker, dict) or marker.get("format") != FORMAT:
        raise DatasetError(f"{path / MARKER}: not a dalog dataset marker")
    if marker.get("version") != VERSION:
        raise DatasetError(f"{path}: dataset version {marker.get('version')}; this dalog "
                           f"reads version {VERSION} (export the recordings again)")
    return Dataset(path)


def _check_folder(root: Path) -> bool:
    """Whether ``root`` is to become a new dataset (absent or an empty folder); refuses
    (one line) anything else that is not a dataset."""
    if root.exists() and not root.is_dir():
        raise DatasetError(f"{root}: exists and is not a folder")
    if is_dataset(root):
        open_dataset(root)  # its marker is checked
        return False
    if root.exists() and any(root.iterdir()):
        raise DatasetError(f"{root}: not a dalog dataset (no {MARKER}) and not empty; "
                           "give a new or empty folder, or an existing dataset")
    return True


def _create(root: Path) -> None:
    root.mkdir(parents=True, exist_ok=True)
    with fsio.atomic_output(root / MARKER) as marker:
        marker.write(msgspec.json.encode({"format": FORMAT, "version": VERSION}))


@contextmanager
def _locked(root: Path) -> Iterator[None]:
    with (root / ".lock").open("a") as lock:
        try:
            fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise DatasetError(f"{root}: another export is writing this dataset") from None
        yield


def plan(ds: Dataset, paths: Sequence[Path]) -> tuple[list[Source], list[str]]:
    """The recordings of ``paths`` to add and those already there (by content); refuses
    (one line) a name the dataset or an earlier path holds with another content."""
    have = ds.index()
    hashes = {h for h, _ in have.values()}
    new: dict[str, Source] = {}
    skipped: list[str] = []
    for path in paths:
        s = source_of(path)
        if s.file in have and have[s.file][0] != s.sha256:
            old = have[s.file][1]
            what = ("changed since it was exported" if old == str(path.resolve()) else
                    f"another recording named {s.file} is already there (from {old})")
            raise DatasetError(f"{path}: {what}: sha256 differs from the dataset's "
                               f"({ds.root}); export it to another dataset or rename it")
        if s.file in new and new[s.file].sha256 != s.sha256:
            raise DatasetError(f"{path}: two different recordings named {s.file} "
                               f"({new[s.file].path} and {path})")
        if s.sha256 in hashes or s.file in new:
            skipped.append(str(path))
            continue
        hashes.add(s.sha256 or "")
        new[s.file] = s._replace(path=str(path.resolve()))
    return list(new.values()), skipped


def append(root: str | Path, paths: Sequence[Path], *, executor: Executor | None = None,
           advance: Callable[[int], None] | None = None) -> ExportSummary:
    """Add the recordings of ``paths`` to the dataset at ``root``, created if new (and
    removed again, as the folder was, if the first export fails)."""
    root = Path(root)
    if not _check_folder(root):
        with _locked(root):
            for stale in root.glob(".incoming-*"):
                shutil.rmtree(stale)
            ds = open_dataset(root)
            return _add(ds, *plan(ds, paths), executor, advance)
    existed = root.exists()
    new, skipped = plan(Dataset(root), paths)  # every file checked before the folder is made
    _create(root)
    try:
        with _locked(root):
            return _add(open_dataset(root), new, skipped, executor, advance)
    except BaseException:
        if existed:
            for child in root.iterdir():
                if child.is_dir():
                    shutil.rmtree(child)
                else:
                    child.unlink()
        else:
            shutil.rmtree(root, ignore_errors=True)
        raise


def _add(ds: Dataset, new: Sequence[Source], skipped: Sequence[str],
         executor: Executor | None, advance: Callable[[int], None] | None
         ) -> ExportSummary:
    if not new:
        return ExportSummary(ds.root, (), tuple(skipped), None)
    part = f"{len(ds.parts) + 1:06d}"
    while (ds.root / "parts" / part).exists():
        part = f"{int(part) + 1:06d}"
    incoming = ds.root / f".incoming-{part}"
    try:
        write_parts(incoming, chunks(new), executor, advance, sync=True)
        for folder in (incoming, *incoming.iterdir()):
            _fsync_dir(folder)
        (ds.root / "parts").mkdir(exist_ok=True)
        os.replace(incoming, ds.root / "parts" / part)
        _fsync_dir(ds.root / "parts")
    except BaseException:
        shutil.rmtree(incoming, ignore_errors=True)
        raise
    return ExportSummary(ds.root, tuple(s.path for s in new), tuple(skipped), part)


def keys_of(paths: Sequence[Path]) -> list[str]:
    """The ``file`` key of each recording: its name, or the path as given when two share
    a name. Refuses a file given twice."""
    seen: set[Path] = set()
    for p in paths:
        if p.exists() and p.resolve() in seen:
            raise ParameterError(f"{p}: given twice")
        seen.add(p.resolve())
    by_name = len({p.name for p in paths}) == len(paths)
    return [p.name if by_name else str(p) for p in paths]


def read(paths: Sequence[Path], folder: Path, tables: Sequence[str] = STORED, *,
         executor: Executor | None = None, advance: Callable[[int], None] | None = None
         ) -> Dataset:
    """The recordings of ``paths`` as a dataset of only ``tables``, written into
    ``folder`` (a new or empty scratch folder: none of a real dataset's checks), in
    chunks of half the size (the workers' loads end closer together)."""
    sources = [source_of(p, k, hashed=False) for p, k in zip(paths, keys_of(paths),
                                                              strict=True)]
    work = chunks(sources, tables, files=CHUNK_FILES // 2)
    write_parts(folder / "parts" / "000001", work, executor, advance)
    return Dataset(folder)


def read_frames(paths: Sequence[Path], tables: Sequence[str] = STORED, *,
                executor: Executor | None = None,
                advance: Callable[[int], None] | None = None) -> dict[str, pl.DataFrame]:
    """The tables of ``paths`` in memory, concatenated (for a few recordings)."""
    sources = [source_of(p, k, hashed=False) for p, k in zip(paths, keys_of(paths),
                                                              strict=True)]
    work = chunks(sources, tables)
    parts: dict[str, list[pl.DataFrame]] = {name: [] for name in tables}
    sizes = [len(c.sources) for c in work]
    for result in run(read_chunk, work, executor, advance=advance, sizes=sizes):
        for name, data in result.items():
            parts[name].append(pl.read_parquet(data))
    return {name: (pl.concat(dfs) if dfs else pl.DataFrame(schema=ex.SCHEMAS[name]))
            for name, dfs in parts.items()}


def export_folder(paths: Sequence[Path], out_dir: Path, fmt: str, *, overwrite: bool = False,
                  executor: Executor | None = None,
                  advance: Callable[[int], None] | None = None) -> list[Path]:
    """Every table of the recordings of ``paths`` as one file each in ``out_dir``
    (``dalog export -o``): checked first, read into a scratch dataset, then streamed out."""
    import tempfile

    from dalog import table_files as tf

    tf.targets(ex.TABLE_NAMES, out_dir, fmt, overwrite=overwrite)  # refuse before reading
    with tempfile.TemporaryDirectory(prefix="dalog-export-") as tmp:
        data = read(paths, Path(tmp), executor=executor, advance=advance)
        tabs = {name: data.stream(name) for name in ex.TABLE_NAMES}
        return tf.write_tables(tabs, out_dir, tf.check_format(fmt), overwrite=overwrite)
