"""The data API: ``dalog.load(...)`` gives the tables of many sessions as polars LazyFrames.

    import dalog
    data = dalog.load("recordings/")          # a folder of recordings, files, or a dataset
    data.sessions.collect()                   # one row per recording
    data.reward.filter(pl.col("value") == -1).collect()
    dalog.analysis.utterance_table(data)      # every analysis takes it as it is

Every table has the fixed schema of :data:`dalog.tables.export.SCHEMAS` (``docs/DATA.md``):
the same typed columns whatever the learner or the splits, ``log_time`` a UTC timestamp.
A dataset (``dalog export --dataset``) is scanned lazily, so queries stream over it and
read only the columns they use; recordings are read into memory first (on every core).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from contextlib import nullcontext
from pathlib import Path

import polars as pl

from dalog.errors import FileFormatError
from dalog.reduce.check import lenient_reads
from dalog.tables import dataset as ds
from dalog.tables.export import TABLE_NAMES
from dalog.tables.tasks import executor_for

Source = str | Path


class Data(Mapping[str, pl.LazyFrame]):
    """The tables of many sessions by name (``data["reward"]`` or ``data.reward``):
    every event kind, ``sessions`` (one row per recording) and the tidy ``q_values``."""

    def __init__(self, frames: Mapping[str, pl.LazyFrame], origin: str) -> None:
        self._frames = dict(frames)
        #: What was loaded (a dataset folder, or a summary of the files).
        self.origin = origin

    def __getitem__(self, name: str) -> pl.LazyFrame:
        try:
            return self._frames[name]
        except KeyError:
            raise KeyError(f"no table {name!r} (tables: {', '.join(self._frames)})") from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._frames)

    def __len__(self) -> int:
        return len(self._frames)

    def __getattr__(self, name: str) -> pl.LazyFrame:
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            return self[name]
        except KeyError as exc:
            raise AttributeError(str(exc)) from None

    def __repr__(self) -> str:
        return f"<dalog.Data {self.origin}: {', '.join(self._frames)}>"


def recordings_in(sources: Source | Sequence[Source]) -> list[Path]:
    """The recordings named by ``sources``: files as given, folders' ``*.mcap`` sorted."""
    items = [sources] if isinstance(sources, str | Path) else list(sources)
    out: list[Path] = []
    for item in map(Path, items):
        if item.is_dir():
            found = sorted(item.glob("*.mcap"))
            if not found:
                raise FileFormatError(f"{item}: no recordings (*.mcap) and not a dataset")
            out.extend(found)
        else:
            out.append(item)
    return out


def load(sources: Source | Sequence[Source], *, jobs: int | None = None,
         lenient: bool = False) -> Data:
    """The tables of a dataset folder, or of recordings (files and folders of them).

    Parameters
    ----------
    sources
        A dataset folder (``dalog export --dataset``), or recordings: ``.mcap`` files and
        folders of them (searched recursively), one or a sequence.
    jobs
        Worker processes reading recordings (default: every core; ignored for a dataset,
        which polars scans itself).
    lenient
        A recording that breaks the protocol is one warning and is read anyway, instead
        of a :class:`~dalog.errors.ProtocolError` (:mod:`dalog.reduce.check`).

    Returns
    -------
    Data
        Every table of docs/DATA.md as a polars LazyFrame, by name
        (``data.turns``, ``data["q_values"]``), with the same typed columns whatever the
        learner.
    """
    if isinstance(sources, str | Path) and ds.is_dataset(Path(sources)):
        dataset = ds.open_dataset(sources)
        return Data(dataset.tables(), str(dataset.root))
    from dalog.run.progress import describe_files
    from dalog.tables.export import q_values

    paths = recordings_in(sources)
    chunks = -(-len(paths) // ds.CHUNK_FILES)
    with lenient_reads() if lenient else nullcontext(), executor_for(
            chunks, jobs, preload=["dalog.tables.dataset"]) as executor:
        frames = ds.read_frames(paths, executor=executor)
    tables = {name: frames[name].lazy() for name in ds.STORED}
    tables["q_values"] = q_values(tables["q_snapshot"])
    return Data({name: tables[name] for name in TABLE_NAMES}, describe_files(paths))


def read_tables(sources: Source | Sequence[Source]) -> dict[str, pl.DataFrame]:
    """Every table of ``sources`` in memory, concatenated (:func:`load`, collected; ``file``
    = the file name, or the path as given when two files share a name): for a few
    recordings, e.g. a figure's."""
    return {name: lf.collect() for name, lf in load(sources).items()}
