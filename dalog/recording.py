"""File-level operations that join the MCAP adapter to the pure transforms."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import msgspec

from dalog import export as ex
from dalog.errors import DalogError
from dalog.info import RecordingInfo, summarize
from dalog.mcap import open_recording


def summarize_file(path: str | Path) -> RecordingInfo:
    """The summary of one recording (finished or not)."""
    rec = open_recording(path)
    info = summarize((m.event for m in rec.messages()), file=str(path))
    # Whether the file is finished is only known once its stream has been read.
    return msgspec.structs.replace(info, finished=rec.finished,
                                   trailing_bytes=rec.trailing_bytes)


def export_files(
    files: Iterable[str | Path], out_dir: str | Path, fmt: str, *, overwrite: bool = False
) -> list[Path]:
    """Read every file, then write the concatenated tables (nothing is written on error)."""
    if fmt not in ex.FORMATS:
        raise DalogError(f"unknown export format '{fmt}' (choose from {', '.join(ex.FORMATS)})")
    per_file = []
    for f in files:
        rec = open_recording(f)
        per_file.append(ex.tables(((m.event, m.log_time_ns) for m in rec.messages()),
                                  file=Path(f).name))
    return ex.write_tables(ex.concat_tables(per_file), out_dir, fmt,
                           overwrite=overwrite)
