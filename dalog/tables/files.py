"""The tables of :mod:`dalog.tables.export` written as files: parquet, csv (lists of names joined
with ``|``, lists of structs as JSON) or ndjson, each complete or not there
(:mod:`dalog.run.fsio`), in memory bounded by a part of the table whatever its size."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Final, Literal

import polars as pl
import pyarrow as pa

from dalog.errors import DalogError, OutputExistsError

Format = Literal["parquet", "csv", "ndjson"]
FORMATS: tuple[Format, ...] = ("parquet", "csv", "ndjson")


def _json_column(name: str) -> pl.Expr:
    prefix = f'{{"{name}":'
    return (pl.struct(pl.col(name)).struct.json_encode().str.strip_prefix(prefix)
            .str.strip_suffix("}").alias(name))


def for_csv(schema: pl.Schema) -> list[pl.Expr]:
    """The columns of ``schema`` for csv: lists of names joined by ``|``, lists of structs
    as JSON."""
    out = []
    for c, t in schema.items():
        if isinstance(t, pl.List) and isinstance(t.inner, pl.Struct):
            out.append(_json_column(c))
        elif isinstance(t, pl.List):
            out.append(pl.col(c).list.join("|"))
        else:
            out.append(pl.col(c))
    return out


def write_frame(df: pl.DataFrame | pl.LazyFrame | Iterable[pl.DataFrame], path: Path,
                fmt: Format) -> None:
    """Write one table in ``fmt``: a frame, a lazy one (streamed from its source to the
    file) or its parts (:func:`write_parts`)."""
    if not isinstance(df, pl.DataFrame | pl.LazyFrame):
        write_parts(df, path, fmt)
        return
    lf = df.lazy()
    if fmt == "parquet":
        lf.sink_parquet(path)
    elif fmt == "csv":
        lf.select(for_csv(lf.collect_schema())).sink_csv(path)
    else:
        lf.sink_ndjson(path)


#: About this many bytes of arrow per parquet row group :func:`write_parts` writes (a
#: parquet writer keeps every row group's metadata until it closes, so one group per
#: small part would grow with the table: 15,000 groups and +430 MB for the ``q_values``
#: of a 1,000,000-turn recording).
ROW_GROUP_BYTES: Final = 8 << 20


def write_parts(parts: Iterable[pl.DataFrame], path: Path, fmt: Format) -> None:
    """Write a table part by part (csv with one header; parquet in row groups of about
    :data:`ROW_GROUP_BYTES`), in memory bounded by a row group whatever the table's size.
    Give at least one part (it may have no rows): its schema is the file's."""
    import pyarrow.parquet as pq

    with path.open("wb") as stream:
        writer: pq.ParquetWriter | None = None
        held: list[pa.Table] = []
        size = 0
        for i, part in enumerate(parts):
            if fmt == "parquet":
                arrow = part.to_arrow()
                writer = writer or pq.ParquetWriter(stream, arrow.schema, compression="zstd")
                if arrow.num_rows == 0 and (held or i > 0):
                    continue
                held.append(arrow)
                size += arrow.nbytes
                if size >= ROW_GROUP_BYTES:
                    writer.write_table(pa.concat_tables(held))
                    held, size = [], 0
            elif fmt == "csv":
                part.select(for_csv(part.schema)).write_csv(stream, include_header=i == 0)
            else:
                part.write_ndjson(stream)
        if writer is not None:
            if held:
                writer.write_table(pa.concat_tables(held))
            writer.close()


def targets(names: Iterable[str], out_dir: str | Path, fmt: str, *, overwrite: bool = False
            ) -> dict[str, Path]:
    """``out_dir/<name>.<fmt>`` of each table, checked: refuses (one line) an existing
    one unless ``overwrite``, and an ``out_dir`` that is not a folder."""
    from dalog.run.folders import check_output_folder

    check_format(fmt)
    out = Path(out_dir)
    check_output_folder(out)
    paths = {name: out / f"{name}.{fmt}" for name in names}
    if not overwrite:
        existing = [str(p) for p in paths.values() if p.exists()]
        if existing:
            raise OutputExistsError(
                f"{existing[0]}: already exists (use --force to overwrite)")
    return paths


def write_tables(tabs: Mapping[str, pl.DataFrame | pl.LazyFrame | Iterable[pl.DataFrame]],
                 out_dir: str | Path,
                 fmt: Format, *, overwrite: bool = False) -> list[Path]:
    """Write each table to ``out_dir/<name>.<fmt>``; refuses to overwrite unless asked.

    Every target is checked before anything is written, so a refusal writes nothing; the
    tables appear together, only once every one is complete (:func:`dalog.run.folders.
    atomic_files`): a failure (no space, read-only) leaves no table and no temporary. The
    folder is made if missing; its parent must exist.
    """
    from dalog.run.folders import atomic_files

    paths = targets(tabs, out_dir, fmt, overwrite=overwrite)
    with atomic_files(out_dir) as tmp:
        for name, df in tabs.items():
            write_frame(df, tmp / paths[name].name, fmt)
    return list(paths.values())


def check_format(fmt: str) -> Format:
    """``fmt`` if it is an export format, else a one-line DalogError."""
    if fmt not in FORMATS:
        raise DalogError(f"unknown export format '{fmt}' (choose from {', '.join(FORMATS)})")
    return fmt
