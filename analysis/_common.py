"""Shared plumbing of the analysis scripts: arguments, loading recordings, writing output.

Not a script. Every script reads a folder of recordings (``*.mcap``, default
``recordings/``) through :func:`dalog.load` and prints markdown, or
writes it with ``-o FILE``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

import polars as pl

from dalog.errors import DalogError

DEFAULT_FOLDER = Path("recordings")


def parser(doc: str | None) -> argparse.ArgumentParser:
    first = (doc or "").strip().splitlines()[0] if doc else None
    ap = argparse.ArgumentParser(description=first)
    ap.add_argument("folder", nargs="?", type=Path, default=DEFAULT_FOLDER,
                    help="folder of recordings (*.mcap; default: recordings/)")
    ap.add_argument("-o", "--out", type=Path, default=None,
                    help="write the markdown here instead of printing it")
    return ap


def recordings(folder: Path) -> list[Path]:
    if not folder.is_dir():
        raise DalogError(f"{folder}: no such folder of recordings")
    files = sorted(folder.glob("*.mcap"))
    if not files:
        raise DalogError(f"{folder}: holds no recordings (*.mcap)")
    return files


def load(folder: Path) -> dict[str, pl.DataFrame]:
    """The export tables of every recording in ``folder``."""
    import dalog

    return {name: lf.collect() for name, lf in dalog.load(recordings(folder)).items()}


def emit(text: str, out: Path | None) -> None:
    if out is None:
        sys.stdout.write(text)
    else:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)


def run(main: Callable[[], None]) -> None:
    """Run a script's main, turning dalog errors into one line and exit code 2."""
    try:
        main()
    except DalogError as exc:
        sys.stderr.write(f"error: {exc}\n")
        sys.exit(2)
