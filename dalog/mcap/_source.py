"""What a reader reads from: a path or a binary stream, and its name in messages."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import IO

from dalog.errors import FileFormatError

Source = str | os.PathLike[str] | IO[bytes]


def name_of(source: object) -> str:
    """The name of a path or stream for messages (``<stream>`` when it has none)."""
    if isinstance(source, str | os.PathLike):
        return os.fspath(source)
    name = getattr(source, "name", None)
    return name if isinstance(name, str) else "<stream>"


def open_path(path: str | os.PathLike[str]) -> IO[bytes]:
    """A path opened for reading; a one-line FileFormatError if it cannot be."""
    try:
        return open(path, "rb")
    except IsADirectoryError:
        raise FileFormatError(f"{os.fspath(path)}: is a directory, not a recording") from None
    except FileNotFoundError:
        raise FileFormatError(f"{os.fspath(path)}: no such file") from None
    except OSError as exc:
        raise FileFormatError(
            f"{os.fspath(path)}: cannot read: {exc.strerror or exc}") from None


@contextmanager
def opened(source: Source) -> Iterator[IO[bytes]]:
    """A path opened (and closed after), or a stream as it is (left open)."""
    if isinstance(source, str | os.PathLike):
        with open_path(source) as stream:
            yield stream
    else:
        yield source
