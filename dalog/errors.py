"""The one error root of dalog.

Every error that a user can cause (a bad file, a bad parameter, an unknown word) is a
:class:`DalogError`. Its message is a single line that says what went wrong and where
(file, topic, offset, parameter, line number). The CLI prints that line, exits non-zero
and never shows a traceback for it; anything else escaping is a bug in dalog.
"""

from __future__ import annotations

import sys
from typing import Any


class DalogError(Exception):
    """Root of every error dalog raises on bad input."""

    exit_code: int = 2

    def __str__(self) -> str:
        # Always one line, whatever the message contained.
        return " ".join(super().__str__().split())


class FileFormatError(DalogError):
    """A file is not a readable dalog MCAP recording (names file, topic, offset)."""


class ParameterError(DalogError):
    """A learner, teacher or command parameter is unknown or out of range."""


class WorldError(DalogError):
    """A world or lexicon file is malformed, or an event names something it lacks."""


class ParseError(DalogError):
    """An utterance or a line could not be parsed."""


class ProtocolError(DalogError):
    """An event arrived out of order (e.g. a reward before any decision)."""


class OutputExistsError(DalogError):
    """Refusing to overwrite an existing file (or the input itself)."""


class DatasetError(DalogError):
    """A folder is not a dalog dataset, or a recording conflicts with what one holds."""


class ClusterError(DalogError):
    """A Dask cluster cannot be reached or failed (``--cluster``)."""


class StorageError(DalogError):
    """A file cannot be written: a missing folder, a full disk, a file too large, an I/O
    error (names the file and the cause)."""


class VerificationError(DalogError):
    """A recording's derived events differ from a re-reduction."""

    exit_code = 1


class OutputError(DalogError):
    """A file cannot be written: no such folder, no space left, file too large, I/O error."""


class LockedError(OutputExistsError):
    """A recording is being written by another process (it holds the file's lock)."""


def one_line_warning(message: Any, category: type[Warning], filename: str, lineno: int,
                     file: Any = None, line: str | None = None) -> None:
    """A :func:`warnings.showwarning` that prints ``dalog: warning: ...`` as one line (the
    CLI and its worker processes install it)."""
    from dalog.terminal import terminal_text

    sys.stderr.write(f"dalog: warning: {terminal_text(' '.join(str(message).split()))}\n")


class DamagedError(FileFormatError, ProtocolError):
    """Damaged bytes between a recording's records (their CRC failed, the reader skipped
    them): a fault of the file (FileFormatError) that breaks the rule ``whole``
    (ProtocolError), so that ``--lenient`` reads past it like any other violation."""
