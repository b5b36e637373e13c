"""The documented bounds of what dalog reads and writes, checked before any work is done.

A file that claims more than a bound is refused with one line before anything is
allocated or decompressed, so a hostile or damaged file (a zstd bomb, a record length of
2**60, JSON nested thousands deep) costs bounded memory and time:

* :data:`MAX_RECORD_BYTES`: any one record read into memory (a chunk's compressed
  records, an attachment, a top-level message). dalog's own records are far smaller.
* :data:`MAX_CHUNK_BYTES`: a chunk's *declared* uncompressed size; decompression stops at
  the declared size, so a frame that holds more is refused after at most that many bytes.
  dalog writes chunks of 1 MiB (bulk) or one group of messages (live).
* :data:`MAX_MESSAGE_BYTES`: one message's data (a dalog event's JSON; the schemas bound
  every string, so real events are a few kB).
* :data:`MAX_JSON_DEPTH`: nesting of arrays and objects in a message (only the free-form
  ``metadata`` of a SessionStart can nest at all; the learners' events are 4 deep).
"""

from __future__ import annotations

import re
from typing import Final

MAX_RECORD_BYTES: Final = 64 * 1024 * 1024
MAX_CHUNK_BYTES: Final = 64 * 1024 * 1024
MAX_MESSAGE_BYTES: Final = 4 * 1024 * 1024
MAX_JSON_DEPTH: Final = 64

_STRINGS: Final = re.compile(rb'"(?:[^"\\]|\\.)*"', re.DOTALL)
_NOT_BRACKETS: Final = bytes(b for b in range(256) if b not in b"[]{}")


def json_depth(data: bytes) -> int:
    """The deepest nesting of arrays and objects in a JSON text (strings skipped).

    Linear in the data and cheap: the strings are removed by one regex, everything but
    the brackets by :meth:`bytes.translate`, and only the brackets are counted in Python.
    """
    brackets = _STRINGS.sub(b"", data).translate(None, _NOT_BRACKETS)
    depth = deepest = 0
    for b in brackets:
        if b in b"[{":
            depth += 1
            if depth > deepest:
                deepest = depth
        else:
            depth -= 1
    return deepest


def too_deep(data: bytes) -> str | None:
    """Why a message is nested too deeply to decode, or None."""
    if data.count(b"[") + data.count(b"{") <= MAX_JSON_DEPTH:
        return None  # cannot be deeper than its number of brackets
    depth = json_depth(data)
    if depth > MAX_JSON_DEPTH:
        return f"JSON nested {depth} deep (limit {MAX_JSON_DEPTH})"
    return None
