"""Reading an input file the user named: its bytes, or one line saying what and where.

Kept apart from :mod:`dalog.run.fsio` (atomic outputs, locks, signals) so that the
modules that read a world, lexicon, persona or unknowns file import nothing more than
``pathlib`` for it.
"""

from __future__ import annotations

import os
from pathlib import Path

from dalog.errors import DalogError


def read_input(path: str | os.PathLike[str], what: str, error: type[DalogError]) -> bytes:
    """The bytes of an input file, or ``error`` in one line: ``<path>: cannot read <what>
    file: <reason>``."""
    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise error(f"{path}: cannot read {what} file: {exc.strerror}") from None
