"""Writing recordings: :class:`RecordingWriter` and :func:`write_recording`.

Layout (docs/CONTRACTS.md, "MCAP layout"): header profile ``dalog``, library
``dalog <version>``; one channel per event type on its own topic, schema ``dalog.<Type>``
(``jsonschema``), messages ``json``; log time = publish time; MCAP's ``sequence`` holds
``seq`` modulo 2**32; the SessionStart is repeated as the metadata record
:data:`SESSION_METADATA`. Every file has zstd chunks with CRCs, message indexes, a
summary, and a data section CRC: every MCAP reader, indexed or streaming, reads it.

Two modes:

* ``durable`` (live sessions): one chunk per **group** (:meth:`RecordingWriter.write_group`:
  an input event and the events derived from it; :meth:`~RecordingWriter.write` is a group
  of one), written in one ``write``, flushed at once (``fsync=True``: synced, once per
  group). A signal never cuts a group (it is written inside :func:`dalog.run.signals.deferred`);
  SIGKILL can leave only a torn last chunk, which readers drop (its CRC or its length
  tells) and report. The summary is written on close. A path is locked for the writer's
  life (:class:`dalog.run.fsio.LiveFile`): a second writer is refused, even with
  ``overwrite``; ``overwrite`` of a closed file replaces it atomically once the first
  group is written (the old file is never emptied in place). A failed write (no space
  left, file too large) is undone (the file is cut back to its last whole group) and
  raised: as one line (``OutputError``) for a path, as the OSError for a caller's stream.
* ``bulk`` (replays, simulations, recoveries): chunks of :data:`BULK_CHUNK_SIZE`,
  compressed on a worker thread. A path is written through :class:`dalog.run.fsio.AtomicFile`:
  it appears only when :meth:`~RecordingWriter.close` completes; an exception or a signal
  in the ``with`` block (or :meth:`~RecordingWriter.abort`) leaves the old file as it was.

Every event is checked before it is written (``validate=False`` skips the schema check,
for trusted producers only; seq order and log times are always checked) by
:func:`dalog.mcap.validate.fast_validator`, so the writer never writes what the reader
would refuse.
"""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Final, Literal, Self, cast

import msgspec

from dalog import __version__
from dalog import events as ev
from dalog.errors import (
    ParameterError,
    ProtocolError,
)
from dalog.events import codec
from dalog.mcap import _records as r
from dalog.mcap import limits
from dalog.mcap._chunks import ChunkWriter
from dalog.mcap._reader import MESSAGE_ENCODING, PROFILE, SCHEMA_ENCODING
from dalog.mcap._side_writer import EventValidationError, SideWriting, WriterClosedError
from dalog.mcap._source import name_of
from dalog.mcap.validate import fast_validator
from dalog.run import fsio
from dalog.run.signals import deferred

Mode = Literal["durable", "bulk"]
Target = str | os.PathLike[str] | IO[bytes]

LIBRARY: Final = f"dalog {__version__}"
SESSION_METADATA: Final = "dalog.session"
#: Uncompressed chunk size of bulk files (mcap's default).
BULK_CHUNK_SIZE: Final = 1024 * 1024
_NEVER: Final = 2**62  # live chunks end with their group, not by size


class SeqOrderError(ProtocolError, ValueError):
    """An event's ``seq`` does not strictly increase in write order."""


def session_metadata(event: ev.SessionStart) -> dict[str, str]:
    """The string map of the ``dalog.session`` metadata record."""
    return {
        "learner": event.learner,
        "participant": event.participant,
        "seed": str(event.seed),
        "rng": event.rng,
        "experiment": event.experiment,
        "operator": event.operator,
        "lexicon": event.lexicon,
        "world": event.world.name,
        "dalog_version": event.dalog_version,
        "schema_version": str(event.schema_version),
        "params": msgspec.json.encode(event.params, order="sorted").decode(),
        "metadata": msgspec.json.encode(event.metadata, order="sorted").decode(),
    }


_ENCODE: Final = codec.encode
_SESSION_START: Final = ev.SessionStart
#: An event ready to be written: the event, its type, its message bytes, seq, log time.
_Prepared = tuple[ev.Event, type[ev.Event], bytes, int, int]


class RecordingWriter(SideWriting):
    """Writes events to a new MCAP recording (see the module doc for the modes).

    Parameters
    ----------
    target
        A path (an existing file is an :class:`~dalog.errors.OutputExistsError` unless
        ``overwrite``), or a binary stream (left open on close; a stream is finished on
        close whatever happened in the ``with`` block).
    mode
        ``"durable"``: every group of an input and its derived events is one chunk with its
        message index, flushed when written (a live session: a crash loses at most the
        group being written); ``"bulk"``: large chunks, for files written at once
        (replay, simulate).
    fsync
        Durable mode: sync each group to the disk before returning (a path target only).
    overwrite
        Replace an existing file at ``target``, atomically, once the new one is complete.
    validate
        Check every event against the turn protocol as it is written
        (:mod:`dalog.reduce.check`); off only for events already checked.
    inputs
        Files ``target`` must not be (by inode): a command's own inputs.
    side
        Schema names of the side streams (:mod:`dalog.events.side`) the file will carry:
        durable mode defines their channels in the first group with the events' (a
        stream not named here is defined in the group of its first message).
    """

    def __init__(self, target: Target, *, mode: Mode, fsync: bool = False,
                 overwrite: bool = False, validate: bool = True,
                 inputs: Sequence[str | os.PathLike[str]] = (), side: Sequence[str] = ()
                 ) -> None:
        if mode not in ("durable", "bulk"):
            raise ParameterError(f"unknown recording mode {mode!r} (durable or bulk)")
        self.name = name_of(target)
        self.mode: Mode = mode
        self._fsync = fsync
        self._validate = validate
        self._closed = False
        self._kinds: dict[type[ev.Event], tuple[int, Callable[[bytes], None]]] = {}
        # for write()'s fast path: channel id, known-names decoder, the chunk writer
        self._fast: dict[type[ev.Event], tuple[int, Callable[[bytes], object],
                                               ChunkWriter]] = {}
        self._last_seq = -1
        self.messages_written = 0
        self._side_planned = tuple(side)
        self._side: dict[str, int] = {}  # side schema name -> channel
        self._atomic: fsio.AtomicFile | None = None
        self._fd = -1  # the live file (durable mode, path target)
        self._live: fsio.LiveFile | None = None
        stream: IO[bytes] = target  # type: ignore[assignment]  # (a path: below)
        try:
            # (a signal lands once the file is known to the except clause that gives it up)
            with deferred():
                if isinstance(target, str | os.PathLike):
                    stream = self._open_path(Path(target), mode, overwrite, inputs)
            self._stream = stream
            try:
                self._fileno = stream.fileno() if fsync else -1
            except (OSError, AttributeError, io.UnsupportedOperation):
                raise ParameterError(
                    f"{self.name}: fsync=True needs a real file, not this stream") from None
            with deferred():
                self._sink = ChunkWriter(
                    stream, BULK_CHUNK_SIZE if mode == "bulk" else _NEVER, PROFILE, LIBRARY,
                    live=mode == "durable")
                if mode == "durable":
                    stream.flush()
                    self._sync()
        except OSError as exc:
            error = self._write_error(exc)
            self._release()
            raise error from None
        except BaseException:
            self._release()
            raise

    def _open_path(self, path: Path, mode: Mode, overwrite: bool,
                   inputs: Sequence[str | os.PathLike[str]]) -> IO[bytes]:
        if mode == "durable":
            fsio.check_output(path, overwrite=True)  # a folder, not a directory
            try:
                self._live = fsio.LiveFile(path, overwrite=overwrite)
                self._fd = self._live.fd
            except OSError as exc:
                raise fsio.output_error(path, exc) from None
            return cast(IO[bytes], io.FileIO(self._fd, "wb", closefd=False))
        self._atomic = fsio.AtomicFile(path, overwrite=overwrite, inputs=inputs)
        return self._atomic.stream

    def _release(self) -> None:
        """Give up the target: the temporary file of a bulk path, the live file's lock."""
        self._closed = True
        if self._atomic is not None:
            self._atomic.abort()
        if self._live is not None:
            self._live.close()
            self._fd = -1

    def _write_error(self, exc: OSError) -> Exception:
        """What a failed write raises: one line naming the file for a path this writer
        opened; the OSError itself for a caller's stream (the caller words it)."""
        if self._atomic is None and self._fd < 0:
            return exc
        return fsio.output_error(self.name, exc)

    def _sync(self) -> None:
        if self._fsync:
            os.fdatasync(self._fileno) if hasattr(os, "fdatasync") else os.fsync(self._fileno)

    # ---- checks

    def _prepare(self, event: ev.Event, log_time_ns: int, after: int) -> _Prepared:
        """The message of one event, checked (type, seq after ``after``, log time,
        schema)."""
        if self._closed:
            raise WriterClosedError(f"{self.name}: write after the recording was closed")
        cls = type(event)
        if cls not in ev.TOPICS:
            raise EventValidationError(f"{self.name}: {cls.__name__} is not a dalog event type")
        seq = event.seq
        if type(seq) is not int:
            raise EventValidationError(f"{self.name}: seq {seq!r} is not an int")
        if seq <= after:
            raise SeqOrderError(
                f"{self.name}: seq {seq} after seq {after} (must strictly increase)")
        if type(log_time_ns) is not int or not 0 <= log_time_ns < 2**64:
            raise EventValidationError(
                f"{self.name}: seq {seq}: log time {log_time_ns!r} is not an int in [0, 2**64)")
        try:
            data = _ENCODE(event)
        except RecursionError:
            raise EventValidationError(f"{self.name}: seq {seq}: nested too deep to encode "
                                       f"(limit {limits.MAX_JSON_DEPTH})") from None
        if len(data) > limits.MAX_MESSAGE_BYTES:
            raise EventValidationError(f"{self.name}: seq {seq}: message of {len(data)} bytes "
                                       f"(limit {limits.MAX_MESSAGE_BYTES})")
        if cls is _SESSION_START and (why := limits.too_deep(data)) is not None:
            raise EventValidationError(f"{self.name}: seq {seq}: metadata {why}")
        if self._validate:
            kind = self._kinds.get(cls)
            check = fast_validator(cls) if kind is None else kind[1]
            try:
                check(data)
            except msgspec.DecodeError as exc:
                raise EventValidationError(
                    f"{self.name}: seq {seq}: {ev.schema_name(cls)} fails its schema: {exc}"
                ) from None
        return event, cls, data, seq, log_time_ns

    def _channel(self, cls: type[ev.Event]) -> int:
        kind = self._kinds.get(cls)
        if kind is not None:
            return kind[0]
        sink = self._sink
        schema_id = sink.register_schema(ev.schema_name(cls), SCHEMA_ENCODING,
                                         codec.schema_bytes(cls))
        channel = sink.register_channel(ev.TOPICS[cls], MESSAGE_ENCODING, schema_id)
        self._kinds[cls] = (channel, fast_validator(cls))
        return channel

    # ---- writing

    def write(self, event: ev.Event, log_time_ns: int) -> None:
        """Append one event logged at ``log_time_ns`` (ns, 0 <= t < 2**64); in durable
        mode, a group of its own."""
        # The common case of a bulk file, inline: a type already written (so registered),
        # not a SessionStart (no metadata), a valid seq and log time, and a message that
        # the known-names decoder accepts. Anything else, errors included: _write.
        fast = self._fast.get(type(event))
        if fast is not None:
            seq = event.seq
            if (type(seq) is int and seq > self._last_seq and type(log_time_ns) is int
                    and 0 <= log_time_ns < 2**64):
                channel, known, sink = fast
                data = _ENCODE(event)
                try:
                    known(data)
                except Exception:  # a new name, or invalid: _write decides
                    pass
                else:  # sink.add_message, inline (entries first: see ChunkWriter)
                    rec = r.PACK_MESSAGE(r.OP_MESSAGE, 22 + len(data), channel,
                                         seq & 0xFFFFFFFF, log_time_ns, log_time_ns) + data
                    chunk = sink.chunk
                    entries = sink.index.get(channel)
                    if entries is None:
                        entries = sink.index[channel] = []
                    sink.last_channel = channel
                    entries += (log_time_ns, len(chunk))
                    chunk += rec
                    self._last_seq = seq
                    self.messages_written += 1
                    if len(chunk) > sink.chunk_size:
                        try:
                            sink.end_chunk()
                        except OSError as exc:
                            raise self._write_error(exc) from None
                    return
        self._write(event, log_time_ns)

    def _write(self, event: ev.Event, log_time_ns: int) -> None:
        """write(), every case."""
        if self.mode == "durable":
            self.write_group(((event, log_time_ns),))
            return
        prepared = self._prepare(event, log_time_ns, self._last_seq)
        try:
            self._append(prepared)
        except OSError as exc:
            raise self._write_error(exc) from None

    def _append(self, prepared: _Prepared) -> None:
        """A checked message into the bulk chunk being built."""
        event, cls, data, seq, t = prepared
        sink = self._sink
        channel = self._channel(cls)
        sink.add_message(channel, t, data, seq & 0xFFFFFFFF)
        self._last_seq = seq
        self.messages_written += 1
        if cls is _SESSION_START:
            sink.add_metadata(SESSION_METADATA, session_metadata(cast(ev.SessionStart, event)))
        elif self._validate:
            known = fast_validator(cls).known
            if known is not None:
                self._fast[cls] = (channel, known, sink)

    def write_group(self, items: Sequence[tuple[ev.Event, int]]) -> None:
        """Write an input event and the events derived from it as one unit: all are
        checked first (nothing is written if one is refused), then written together
        where no signal cuts them; in durable mode as one chunk, flushed at once (and
        synced once with ``fsync=True``)."""
        prepared: list[_Prepared] = []
        last = self._last_seq
        for event, log_time_ns in items:
            prepared.append(self._prepare(event, log_time_ns, last))
            last = prepared[-1][3]
        if not prepared:
            return
        with deferred():
            if self.mode == "bulk":
                try:
                    for one in prepared:
                        self._append(one)
                except OSError as exc:
                    raise self._write_error(exc) from None
                return
            self._live_group(prepared)

    def _live_group(self, prepared: list[_Prepared]) -> None:
        sink = self._sink
        saved, kinds = sink.state(), dict(self._kinds)
        start: ev.SessionStart | None = None
        try:
            if not self._kinds:
                # every channel in the first chunk: a later damaged chunk can then never
                # take a channel's definition with it (a reader resynchronising after
                # it still knows every channel)
                for cls in ev.EVENT_TYPES:
                    self._channel(cls)
                for name in self._side_planned:
                    self._side_channel(name)
            for event, cls, data, seq, t in prepared:
                sink.add_message(self._channel(cls), t, data, seq & 0xFFFFFFFF)
                if cls is _SESSION_START:
                    start = cast(ev.SessionStart, event)
            sink.flush(None if start is None else (SESSION_METADATA, session_metadata(start)))
            self._sync()
        except OSError as exc:
            sink.restore(saved)
            self._kinds = kinds
            self._cut_back(saved.pos)
            raise self._write_error(exc) from None
        self._last_seq = prepared[-1][3]
        self.messages_written += len(prepared)
        if self._live is not None and self.messages_written == len(prepared):
            self._commit_live()  # the first group

    def _commit_live(self) -> None:
        """A path replaced with ``overwrite`` takes the new recording now that its first
        group is written (fsio.LiveFile: until then the old file is untouched)."""
        assert self._live is not None
        try:
            self._live.commit()
        except OSError as exc:
            raise self._write_error(exc) from None

    def _cut_back(self, pos: int) -> None:
        """Cut a live file back to ``pos`` (the end of its last whole group)."""
        with contextlib.suppress(OSError, AttributeError, io.UnsupportedOperation):
            if self._fd >= 0:
                os.ftruncate(self._fd, pos)
            else:
                self._stream.truncate(pos)
            self._stream.seek(pos)

    # ---- closing

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Finish the file (summary, indexes, footer); a bulk path is renamed into place
        only now. Closing again does nothing."""
        if self._closed:
            return
        self._fast.clear()
        with deferred():
            end = self._sink.state().pos
            try:
                self._sink.finish()
                if self._fd >= 0 or (self._fsync and self._atomic is None):
                    os.fsync(self._stream.fileno())
                if self._live is not None:
                    self._live.commit()
                if self._atomic is not None:
                    self._atomic.commit()
            except OSError as exc:
                if self.mode == "durable":
                    self._cut_back(end)  # unfinished, but every group is there
                raise self._write_error(exc) from None
            finally:
                self._release()

    def abort(self) -> None:
        """Give up writing: a bulk path leaves the old file (if any) as it was; a durable
        file is finished with what it holds (every group written is kept)."""
        if self._atomic is not None and not self._closed:
            self._release()
        else:
            self.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is not None and self._atomic is not None:
            self.abort()
        else:
            self.close()


def write_recording(path: Target, messages: Iterable[tuple[ev.Event, int]],
                    mode: Mode = "bulk", overwrite: bool = False, validate: bool = True,
                    inputs: Sequence[str | os.PathLike[str]] = ()) -> int:
    """Write ``(event, log_time_ns)`` pairs to a new recording; returns how many. A bulk
    path appears only once every message is written (nothing on an error).

    ``validate=False`` is for streams whose every event is already known valid (see
    :class:`RecordingWriter`); ``seq`` order is checked either way.
    """
    with RecordingWriter(path, mode=mode, overwrite=overwrite, validate=validate,
                         inputs=inputs) as writer:
        for event, log_time_ns in messages:
            writer.write(event, log_time_ns)
        return writer.messages_written
