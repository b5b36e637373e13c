"""Side streams written beside the events (:mod:`dalog.events.side`): the part of
:class:`~dalog.mcap._writer.RecordingWriter` that writes them, apart so the writer stays
one screenful of concerns. A side message has no ``seq`` and is never checked against the
turn protocol; in durable mode it is a group of its own (one chunk, flushed, synced with
``fsync``), cut back to the last whole group if the write fails."""

from __future__ import annotations

from collections.abc import Callable
from typing import IO

from dalog.errors import DalogError
from dalog.events import side
from dalog.mcap import limits
from dalog.mcap._chunks import ChunkWriter
from dalog.mcap._reader import MESSAGE_ENCODING, SCHEMA_ENCODING
from dalog.run.signals import deferred


class EventValidationError(DalogError, ValueError):
    """An event (or its log time) cannot be written: the reader would reject it."""


class WriterClosedError(DalogError):
    """A write to a recording writer that is closed."""


class SideWriting:
    """Mixed into the writer: its sink, mode and failure handling are the writer's."""

    name: str
    mode: str
    messages_written: int
    _closed: bool
    _sink: ChunkWriter
    _side: dict[str, int]
    _stream: IO[bytes]
    _sync: Callable[[], None]
    _cut_back: Callable[[int], None]
    _write_error: Callable[[OSError], Exception]

    def _side_channel(self, name: str) -> int:
        channel = self._side.get(name)
        if channel is None:
            stream = side.STREAMS[name]
            schema_id = self._sink.register_schema(name, SCHEMA_ENCODING,
                                                   side.schema_bytes(name))
            channel = self._side[name] = self._sink.register_channel(
                stream.topic, MESSAGE_ENCODING, schema_id)
        return channel

    def write_side(self, message: side.Side, log_time_ns: int,
                   publish_time_ns: int | None = None) -> None:
        """Append one side-stream message (:mod:`dalog.events.side`): no ``seq``, never
        checked against the turn protocol; in durable mode a group of its own (one
        chunk, flushed, synced with ``fsync``). ``publish_time_ns``: a medium's capture
        time (default: the log time)."""
        stream = side.STREAM_OF.get(type(message))
        if stream is None:
            raise EventValidationError(f"{self.name}: {type(message).__name__} is not a "
                                       "side stream")
        self.write_side_raw(stream.schema, side.encode(message), log_time_ns,
                            publish_time_ns)

    def write_side_raw(self, schema: str, data: bytes, log_time_ns: int,
                       publish_time_ns: int | None = None) -> None:
        """:meth:`write_side` of a message already encoded (a copy: ``replay``)."""
        if self._closed:
            raise WriterClosedError(f"{self.name}: write after the recording was closed")
        stream = side.STREAMS.get(schema)
        if stream is None:
            raise EventValidationError(f"{self.name}: {schema} is not a side stream")
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        for t in (log_time_ns, publish):
            if type(t) is not int or not 0 <= t < 2**64:
                raise EventValidationError(f"{self.name}: {stream.topic}: time {t!r} is not "
                                           "an int in [0, 2**64)")
        if len(data) > limits.MAX_MESSAGE_BYTES:
            raise EventValidationError(f"{self.name}: {stream.topic}: message of {len(data)} "
                                       f"bytes (limit {limits.MAX_MESSAGE_BYTES})")
        sink = self._sink
        with deferred():
            saved, known = sink.state(), dict(self._side)
            try:
                sink.add_message(self._side_channel(schema), log_time_ns, data, 0, publish)
                if self.mode == "durable":
                    sink.flush(None)
                    self._sync()
            except OSError as exc:
                if self.mode == "durable":
                    sink.restore(saved)
                    self._side = known
                    self._cut_back(saved.pos)
                raise self._write_error(exc) from None
        self.messages_written += 1
