"""The MCAP adapter: the only part of dalog that reads or writes the MCAP format.

* :mod:`~dalog.mcap.records` (the format's records), :mod:`~dalog.mcap.scan` (framing in
  bounded memory, CRCs, resynchronisation), :mod:`~dalog.mcap.stream` (every record of
  any MCAP file: passes the MCAP conformance suite), :mod:`~dalog.mcap.limits`;
* :mod:`~dalog.mcap.reader` (dalog's typed events on top), :mod:`~dalog.mcap.decode` and
  :mod:`~dalog.mcap.validate` (fast validating decoders and the writer's check);
* :mod:`~dalog.mcap.chunks` (the chunked writer), :mod:`~dalog.mcap.writer`
  (:class:`RecordingWriter`: live and bulk files), :mod:`~dalog.mcap.recover`;
* :mod:`~dalog.mcap.indexed`: what mcap's own indexed reader sees (the only use of the
  ``mcap`` package at run time: dalog reads and writes with its own code, measured
  faster in ``benchmarks/bench_io.py``).

The names below are the API the rest of dalog uses.
"""

from __future__ import annotations

from dalog.mcap.indexed import indexed_message_count
from dalog.mcap.limits import MAX_CHUNK_BYTES, MAX_JSON_DEPTH, MAX_MESSAGE_BYTES
from dalog.mcap.reader import (
    PROFILE,
    DalogWarning,
    Message,
    ProtocolViolationWarning,
    RawMessage,
    Recording,
    UnfinishedRecordingWarning,
    iter_events,
    iter_messages,
    open_recording,
    read_events,
    read_messages,
    session_start,
)
from dalog.mcap.records import MAGIC
from dalog.mcap.recover import RecoverReport, recover
from dalog.mcap.stream import iter_records
from dalog.mcap.writer import (
    BULK_CHUNK_SIZE,
    LIBRARY,
    SESSION_METADATA,
    EventValidationError,
    Mode,
    RecordingWriter,
    SeqOrderError,
    WriterClosedError,
    write_recording,
)

__all__ = [
    "BULK_CHUNK_SIZE",
    "LIBRARY",
    "MAGIC",
    "MAX_CHUNK_BYTES",
    "MAX_JSON_DEPTH",
    "MAX_MESSAGE_BYTES",
    "PROFILE",
    "SESSION_METADATA",
    "DalogWarning",
    "EventValidationError",
    "Message",
    "Mode",
    "ProtocolViolationWarning",
    "RawMessage",
    "Recording",
    "RecordingWriter",
    "RecoverReport",
    "SeqOrderError",
    "UnfinishedRecordingWarning",
    "WriterClosedError",
    "indexed_message_count",
    "iter_events",
    "iter_messages",
    "iter_records",
    "open_recording",
    "read_events",
    "read_messages",
    "recover",
    "session_start",
    "write_recording",
]
