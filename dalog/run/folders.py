"""Outputs that are folders: one rule for where they go, and a set of files written whole
or not at all (docs/CONTRACTS.md, "Outputs").

* **The folder an output goes into must exist**: dalog never makes a missing parent (a
  typo in a path is one line, not a tree of new folders). An output that *is* a folder
  (``export -o DIR``, ``view --save DIR/``, ``simulate -o DIR/``) is made if missing,
  itself only: :func:`output_folder`.
* :func:`atomic_files`: the files of one output written into a temporary folder beside
  the target, then moved in: a new folder by one rename, into an existing one file by
  file (renames need no space, so once every file is written whole nothing can fail for
  want of it). Any error, Ctrl-C or SIGTERM removes the temporary folder and all in it:
  no partial output, no temporary left, the old files as they were.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from dalog.errors import OutputError
from dalog.run.fsio import PathLike, output_error
from dalog.run.signals import deferred


def check_output_folder(out: Path) -> None:
    """Refuse (one line) an output folder whose parent is missing, or a file in its place."""
    parent = out.absolute().parent
    if not parent.is_dir():
        raise OutputError(f"{out}: the folder {parent} does not exist" if not parent.exists()
                          else f"{out}: {parent} is not a folder")
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder")


def output_folder(path: PathLike) -> Path:
    """The output folder ``path``, made if missing (its parent must exist); one line
    (:class:`~dalog.errors.OutputError`) for a missing parent or a folder that cannot be
    made (read-only, no space)."""
    out = Path(path)
    check_output_folder(out)
    try:
        out.mkdir(exist_ok=True)
    except OSError as exc:
        raise output_error(out, exc) from None
    return out


@contextlib.contextmanager
def atomic_files(path: PathLike) -> Iterator[Path]:
    """A temporary folder to write the files of the output folder ``path`` into (see the
    module doc); when the block ends normally they are in ``path``."""
    out = Path(path)
    check_output_folder(out)
    tmp: Path | None = None
    try:
        with deferred():  # (a signal lands once the finally below knows the folder)
            tmp = Path(tempfile.mkdtemp(prefix=f".{out.absolute().name}.", suffix=".part",
                                        dir=out.absolute().parent))
        yield tmp
        with deferred():
            if not out.exists():
                os.rename(tmp, out)
                tmp = None
            else:
                for f in sorted(tmp.iterdir()):
                    os.replace(f, out / f.name)
    except OSError as exc:
        raise output_error(out, exc) from None
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
