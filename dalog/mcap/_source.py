"""What a reader reads from: a path or a binary stream, and its name in messages."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import IO

from dalog.errors import FileFormatError
from dalog.run.inputs import open_regular

Source = str | os.PathLike[str] | IO[bytes]


def name_of(source: object) -> str:
    """The name of a path or stream for messages (``<stream>`` when it has none)."""
    if isinstance(source, str | os.PathLike):
        return os.fspath(source)
    name = getattr(source, "name", None)
    return name if isinstance(name, str) else "<stream>"


def open_path(path: str | os.PathLike[str]) -> IO[bytes]:
    """A recording's path opened for reading, bounded by its size at open; a one-line
    FileFormatError if it cannot be, or if it is not a regular file (``/dev/zero``, a
    pipe, a directory: :func:`dalog.run.inputs.open_regular`)."""
    return open_regular(path, FileFormatError)


@contextmanager
def opened(source: Source) -> Iterator[IO[bytes]]:
    """A path opened (and closed after), or a stream as it is (left open)."""
    if isinstance(source, str | os.PathLike):
        with open_path(source) as stream:
            yield stream
    else:
        yield source
