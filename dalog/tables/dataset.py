"""A session dataset: many recordings as one partitioned parquet dataset.

``dalog export --dataset DIR`` writes and appends to it; ``dalog table --from DIR``,
:func:`dalog.load` and :mod:`dalog.analysis` read it as polars lazy queries. Decisions
(also in ``docs/DATA.md``):

* **Layout.** ``DIR/dalog-dataset.json`` marks the folder (format and version).
  ``DIR/parts/<part>/<table>/<chunk>.parquet``: one part per export that added
  recordings, one folder per table (every event kind and ``sessions``, with the fixed
  schemas of :data:`dalog.tables.export.SCHEMAS`), one file per chunk of recordings. The tidy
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
  :data:`~dalog.tables.dataset_chunks.CHUNK_BYTES`; :mod:`dalog.tables.dataset_chunks` reads them),
  not by workers, and chunks are written in input order, so the dataset is
  byte-identical whatever ``--jobs`` or ``--cluster``.
"""

from __future__ import annotations

import fcntl
import os
import shutil
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Final, NamedTuple

import msgspec
import polars as pl
import pyarrow.parquet as pq

from dalog.errors import DatasetError, ParameterError
from dalog.run import fsio
from dalog.run.folders import output_folder
from dalog.run.parallel import Executor
from dalog.tables import export as ex
from dalog.tables.dataset_chunks import (
    CHUNK_FILES,
    STORED,
    Source,
    chunks,
    fsync_dir,
    read_chunk,
    source_of,
    write_parts,
)
from dalog.tables.tasks import run

MARKER: Final = "dalog-dataset.json"
FORMAT: Final = "dalog-dataset"
VERSION: Final = 1

__all__ = [
    "CHUNK_FILES", "FORMAT", "MARKER", "STORED", "VERSION", "Dataset", "ExportSummary",
    "Source", "append", "chunks", "export_folder", "is_dataset", "keys_of", "open_dataset",
    "plan", "read", "read_chunk", "read_frames", "source_of",
]


class ExportSummary(NamedTuple):
    """What :func:`append` did."""

    root: Path
    added: tuple[str, ...]
    skipped: tuple[str, ...]
    part: str | None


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
        """Every table (:data:`dalog.tables.export.TABLE_NAMES`) as a lazy frame."""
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
    output_folder(root)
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
            fsync_dir(folder)
        (ds.root / "parts").mkdir(exist_ok=True)
        os.replace(incoming, ds.root / "parts" / part)
        fsync_dir(ds.root / "parts")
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


#: The tables ``dalog export -o`` writes: the event tables, ``sessions``, ``q_values`` and
#: ``media`` (the side streams' times and sizes, :mod:`dalog.tables.media`).
EXPORTED: Final[tuple[str, ...]] = (*ex.TABLE_NAMES, "media")


def export_folder(paths: Sequence[Path], out_dir: Path, fmt: str, *, overwrite: bool = False,
                  executor: Executor | None = None,
                  advance: Callable[[int], None] | None = None) -> list[Path]:
    """Every table of the recordings of ``paths`` as one file each in ``out_dir``
    (``dalog export -o``): checked first, read into a scratch dataset, then streamed out."""
    import tempfile

    from dalog.tables import files as tf
    from dalog.tables.media import media_frame

    tf.targets(EXPORTED, out_dir, fmt, overwrite=overwrite)  # refuse before reading
    with tempfile.TemporaryDirectory(prefix="dalog-export-") as tmp:
        data = read(paths, Path(tmp), executor=executor, advance=advance)
        tabs: dict[str, Any] = {name: data.stream(name) for name in ex.TABLE_NAMES}
        # the side streams' times and sizes (a second pass over the files that have any)
        tabs["media"] = media_frame(paths)
        return tf.write_tables(tabs, out_dir, tf.check_format(fmt), overwrite=overwrite)
