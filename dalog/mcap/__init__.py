"""The MCAP adapter: the only part of dalog that reads or writes the MCAP format.

* :mod:`~dalog.mcap._records` (the format's records), :mod:`~dalog.mcap.scan` (framing in
  bounded memory, CRCs, resynchronisation), :mod:`~dalog.mcap._stream` (every record of
  any MCAP file: passes the MCAP conformance suite), :mod:`~dalog.mcap.limits`;
* :mod:`~dalog.mcap._reader` (dalog's typed events on top), :mod:`~dalog.mcap.decode` and
  :mod:`~dalog.mcap.validate` (fast validating decoders and the writer's check);
* :mod:`~dalog.mcap._chunks` (the chunked writer), :mod:`~dalog.mcap._writer`
  (:class:`RecordingWriter`: live and bulk files), :mod:`~dalog.mcap.recover`;
* :mod:`~dalog.mcap._indexed`: what mcap's own indexed reader sees (the only use of the
  ``mcap`` package at run time: dalog reads and writes with its own code, measured
  faster in ``benchmarks/bench_io.py``).

The names below are the API the rest of dalog uses.
"""

from __future__ import annotations

from dalog.mcap._indexed import indexed_message_count as indexed_message_count
from dalog.mcap._indexed import summary_topics as summary_topics
from dalog.mcap._reader import PROFILE as PROFILE
from dalog.mcap._reader import DalogWarning as DalogWarning
from dalog.mcap._reader import Message as Message
from dalog.mcap._reader import ProtocolViolationWarning as ProtocolViolationWarning
from dalog.mcap._reader import RawMessage as RawMessage
from dalog.mcap._reader import Recording as Recording
from dalog.mcap._reader import UnfinishedRecordingWarning as UnfinishedRecordingWarning
from dalog.mcap._reader import iter_events as iter_events
from dalog.mcap._reader import iter_messages as iter_messages
from dalog.mcap._reader import open_recording as open_recording
from dalog.mcap._reader import read_events as read_events
from dalog.mcap._reader import read_messages as read_messages
from dalog.mcap._reader import session_start as session_start
from dalog.mcap._records import MAGIC as MAGIC
from dalog.mcap._side_writer import EventValidationError as EventValidationError
from dalog.mcap._side_writer import WriterClosedError as WriterClosedError
from dalog.mcap._stream import iter_records as iter_records
from dalog.mcap._writer import BULK_CHUNK_SIZE as BULK_CHUNK_SIZE
from dalog.mcap._writer import LIBRARY as LIBRARY
from dalog.mcap._writer import SESSION_METADATA as SESSION_METADATA
from dalog.mcap._writer import Mode as Mode
from dalog.mcap._writer import RecordingWriter as RecordingWriter
from dalog.mcap._writer import SeqOrderError as SeqOrderError
from dalog.mcap._writer import write_recording as write_recording
from dalog.mcap.limits import MAX_CHUNK_BYTES as MAX_CHUNK_BYTES
from dalog.mcap.limits import MAX_JSON_DEPTH as MAX_JSON_DEPTH
from dalog.mcap.limits import MAX_MESSAGE_BYTES as MAX_MESSAGE_BYTES
from dalog.mcap.recover import RecoverReport as RecoverReport
from dalog.mcap.recover import recover as recover

__all__ = [
    # What indexed MCAP readers see in a file (indexed)
    "indexed_message_count",
    "summary_topics",
    # the documented bounds of what dalog reads and writes (limits)
    "MAX_CHUNK_BYTES",
    "MAX_JSON_DEPTH",
    "MAX_MESSAGE_BYTES",
    # The typed-event layer (reader)
    "PROFILE",
    "DalogWarning",
    "Message",
    "ProtocolViolationWarning",
    "RawMessage",
    "Recording",
    "UnfinishedRecordingWarning",
    "iter_events",
    "iter_messages",
    "open_recording",
    "read_events",
    "read_messages",
    "session_start",
    # The MCAP format itself (records)
    "MAGIC",
    # dalog recover (recover)
    "RecoverReport",
    "recover",
    # The generic record layer (stream)
    "iter_records",
    # Writing recordings (writer)
    "BULK_CHUNK_SIZE",
    "LIBRARY",
    "SESSION_METADATA",
    "EventValidationError",
    "Mode",
    "RecordingWriter",
    "SeqOrderError",
    "WriterClosedError",
    "write_recording",
]
