"""Reading an input file the user named: its bytes, or one line saying what and where;
and opening a recording, which must be a regular file (:func:`open_regular`).

Kept apart from :mod:`dalog.run.fsio` (atomic outputs, locks, signals) so that the
modules that read a world, lexicon, persona or unknowns file import nothing more than
``pathlib`` for it.
"""

from __future__ import annotations

import io
import os
import stat
from pathlib import Path
from typing import IO, Any, cast

from dalog.errors import DalogError


def read_input(path: str | os.PathLike[str], what: str, error: type[DalogError]) -> bytes:
    """The bytes of an input file, or ``error`` in one line: ``<path>: cannot read <what>
    file: <reason>``."""
    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise error(f"{path}: cannot read {what} file: {exc.strerror}") from None


_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a pipe"),
          (stat.S_ISSOCK, "a socket"))


class SizedFile:
    """A regular file read no further than its size when it was opened: a file that grows
    while it is read (a session still being recorded) is read as it was then, and nothing
    is read without bound. Seeking from the end is from that size."""

    def __init__(self, f: io.BufferedReader, size: int) -> None:
        self._f, self.size = f, size
        self.name = f.name

    def _left(self) -> int:
        return max(self.size - self._f.tell(), 0)

    def read(self, n: int = -1) -> bytes:
        left = self._left()
        return self._f.read(left if n is None or n < 0 else min(n, left))

    def readinto(self, buffer: Any) -> int:
        view = memoryview(buffer).cast("B")
        n = min(len(view), self._left())
        return self._f.readinto(view[:n]) if n else 0

    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        if whence == os.SEEK_END:
            return self._f.seek(self.size + offset)
        return self._f.seek(offset, whence)

    def tell(self) -> int:
        return self._f.tell()

    def fileno(self) -> int:
        return self._f.fileno()

    def seekable(self) -> bool:
        return True

    def readable(self) -> bool:
        return True

    def close(self) -> None:
        self._f.close()

    @property
    def closed(self) -> bool:
        return self._f.closed

    def __enter__(self) -> SizedFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_regular(path: str | os.PathLike[str], error: type[DalogError]) -> IO[bytes]:
    """A regular file opened for reading (a symlink followed to one is fine), bounded by
    its size at open (:class:`SizedFile`); anything else (a directory, a device such as
    ``/dev/zero``, a pipe, a socket) is ``error`` in one line before a byte is read."""
    name = os.fspath(path)
    try:  # (stat first: opening a pipe would wait for a writer)
        _check_regular(name, os.stat(path).st_mode, error)
    except FileNotFoundError:
        raise error(f"{name}: no such file") from None
    except OSError as exc:
        raise error(f"{name}: cannot read: {exc.strerror or exc}") from None
    try:
        f = open(path, "rb")  # noqa: SIM115  (closed by the caller, or below)
    except IsADirectoryError:
        raise error(f"{name}: is a directory, not a recording") from None
    except FileNotFoundError:
        raise error(f"{name}: no such file") from None
    except OSError as exc:
        raise error(f"{name}: cannot read: {exc.strerror or exc}") from None
    try:
        st = os.fstat(f.fileno())
    except OSError as exc:
        f.close()
        raise error(f"{name}: cannot read: {exc.strerror or exc}") from None
    try:
        _check_regular(name, st.st_mode, error)
    except DalogError:
        f.close()
        raise
    return cast(IO[bytes], SizedFile(f, st.st_size))


def _check_regular(name: str, mode: int, error: type[DalogError]) -> None:
    if not stat.S_ISREG(mode):
        kind = next((k for test, k in _KINDS if test(mode)), "not a regular file")
        raise error(f"{name}: is {kind}, not a recording (a recording is a regular file)")
