"""The typed-event layer: a dalog recording read as a stream of validated events.

On top of the MCAP framing (:class:`dalog.mcap.scan.Scanner`, the same framing as the
generic record layer of :mod:`dalog.mcap._stream`; the checks of a pass are in
:mod:`dalog.mcap._typed`), this reader accepts only dalog's
conventions and refuses anything else in one line: the header profile ``dalog`` (or
none), schemas ``dalog.<Type>`` with encoding ``jsonschema`` on their own topic (v1's
``/session`` through :mod:`dalog.events.upcast`), messages ``json`` that decode into the type of
their channel's schema (:func:`dalog.mcap.decode.fast_decoder`), ``seq`` strictly
increasing in file order (= write order; log times are not sorted). A foreign file says
``not a dalog recording: profile X`` or ``schema Y on topic Z``.

Reading streams the file: a :class:`Recording` holds nothing but its name and header;
each iteration reads the file again from its start in blocks (bounded memory whatever
the file's size) and checks it to its end: CRCs, the summary's message count, nothing
appended after the footer. An unfinished file (no footer) gives every message of its
complete records (groups), then one :class:`UnfinishedRecordingWarning` naming the
trailing bytes dropped and any damaged bytes skipped.

Every typed pass also checks what the events mean (:mod:`dalog.reduce.check`: session
start first and once, the turn protocol, names in the world, parameters in range) before
its consumer sees them; a reader opened ``lenient`` warns once
(:class:`ProtocolViolationWarning`) instead and reads on.
"""

from __future__ import annotations

import io
import os
import warnings
from collections.abc import Container, Iterator
from contextlib import contextmanager
from typing import IO, Final, cast

from dalog import events as ev
from dalog.errors import FileFormatError, ProtocolError
from dalog.events.side import SIDE_TOPICS
from dalog.mcap import _records as r
from dalog.mcap._source import Source, name_of, open_path
from dalog.mcap._typed import (
    MESSAGE_ENCODING,
    PROFILE,
    SCHEMA_ENCODING,
    Message,
    RawMessage,
    Reading,
)
from dalog.mcap.scan import Damaged, Scanner, tail_is_footer
from dalog.reduce.check import DERIVED_TOPICS, StreamCheck, lenient_default

__all__ = ["MESSAGE_ENCODING", "PROFILE", "SCHEMA_ENCODING", "DalogWarning", "Message",
           "ProtocolViolationWarning", "RawMessage", "Recording",
           "UnfinishedRecordingWarning", "iter_events",
           "iter_messages", "open_recording", "read_events", "read_messages",
           "session_start"]


class DalogWarning(UserWarning):
    """Root of dalog's warnings."""


class UnfinishedRecordingWarning(DalogWarning):
    """A recording has no footer (a crash or a copy in progress): every complete message
    is read; the warning names the trailing bytes dropped and damaged bytes skipped."""


class ProtocolViolationWarning(DalogWarning):
    """A lenient reader met an event that breaks the recording protocol (the one line
    names file, turn and rule); it reads on without checking the rest of the file."""


class _Everything:
    """A container of every topic (to read without decoding anything)."""

    def __contains__(self, item: object) -> bool:
        return True


_EVERYTHING: Final = _Everything()


class Recording:
    """A recording opened for reading (its header read; see the module doc).

    ``finished``: the file ends with a footer and the magic. ``trailing_bytes``: bytes at
    the end of an unfinished file that are no complete record (0 for a finished one);
    ``skipped``: byte ranges of damaged records an unfinished file's reader skipped.
    Both are known once the file was read to its end (else the framing is read for them).
    A stream source is read from where it was when opened (seekable streams can be
    read again). ``lenient``: a violation of the protocol is a warning, not an error
    (default: :func:`dalog.reduce.check.lenient_default`).
    """

    def __init__(self, source: Source, *, lenient: bool | None = None) -> None:
        self.name = name_of(source)
        self.lenient = lenient_default() if lenient is None else lenient
        self._path = source if isinstance(source, str | os.PathLike) else None
        self._stream: IO[bytes] | None = None if self._path is not None else cast(
            IO[bytes], source)
        with self._open() as stream:
            self._start = _tell(stream)
            self.finished = bool(tail_is_footer(stream))
            self._seekable = self._start is not None
            # a pipe cannot be read twice: its header is checked when it is read
            self.profile, self.library = (self._header(stream) if self._seekable
                                          else (None, ""))
        self._done: tuple[int, list[tuple[int, int]]] | None = None  # trailing, skipped
        self._check: StreamCheck | None = None  # the last pass's protocol check
        if self.profile not in (None, "", PROFILE):
            raise FileFormatError(f"{self.name}: not a dalog recording: profile "
                                  f"{self.profile!r}")

    # ---- opening

    @contextmanager
    def _open(self) -> Iterator[IO[bytes]]:
        """The file opened again (closed after), or the caller's stream (left open)."""
        if self._path is not None:
            with open_path(self._path) as stream:
                yield stream
        else:
            assert self._stream is not None
            yield self._stream

    def _rewind(self, stream: IO[bytes]) -> None:
        if self._stream is not None and self._seekable:
            stream.seek(self._start or 0)

    def _header(self, stream: IO[bytes]) -> tuple[str | None, str]:
        """The header's profile and library (profile None: the file ends within it)."""
        scanner = Scanner(stream, finished=False)
        try:
            for op, buf, body, end, at in scanner:
                if op != r.OP_HEADER:
                    raise self._error(f"first record has opcode {op:#04x}, not a header", at)
                header = r.parse(op, buf, body, end)
                assert isinstance(header, r.Header)
                return header.profile, header.library
        except Damaged as exc:
            raise self._error(exc.what, exc.offset) from None
        except r.Corrupt as exc:
            raise self._error(f"bad header: {exc}", 8) from None
        finally:
            self._rewind(stream)
        return None, ""

    def _error(self, what: str, offset: int | None = None, topic: str | None = None,
               chunk: int | None = None) -> FileFormatError:
        where = [self.name]
        if topic is not None:
            where.append(f"topic {topic}")
        if chunk is not None:
            where.append(f"chunk at byte {chunk}, record at byte {offset} of its data")
        elif offset is not None:
            where.append(f"byte {offset}")
        return FileFormatError(f"{': '.join(where)}: {what}")

    # ---- what is known once read

    @property
    def trailing_bytes(self) -> int:
        return self._scanned()[0]

    @property
    def skipped(self) -> list[tuple[int, int]]:
        return self._scanned()[1]

    def _scanned(self) -> tuple[int, list[tuple[int, int]]]:
        if self._done is None:
            for _ in self._messages(False, _EVERYTHING, warn=False, checked=False):
                pass
        assert self._done is not None
        return self._done

    def _warn(self) -> None:
        trailing, skipped = self._scanned()
        damaged = "".join(f"; skipped damaged bytes {a}-{b} ({b - a} bytes)"
                          for a, b in skipped)
        warnings.warn(UnfinishedRecordingWarning(
            f"{self.name}: unfinished recording (no footer); {trailing} trailing bytes "
            f"of an incomplete record dropped{damaged}; every complete message is read"),
            stacklevel=3)

    # ---- reading

    def messages(self, *, warn: bool = True) -> Iterator[Message]:
        """Every message in write order (an unfinished file warns once, at the end)."""
        return cast(Iterator[Message], self._messages(True, (), warn=warn))

    def messages_skipping(self, skip: Container[str], *, warn: bool = True
                          ) -> Iterator[Message | RawMessage]:
        """:meth:`messages`, but those on a topic in ``skip`` are not decoded: they come as
        :class:`RawMessage` (decode one with :meth:`RawMessage.decode`). For readers that
        need few of a topic's messages, e.g. the last Q snapshots of a long session."""
        return cast(Iterator[Message | RawMessage], self._messages(True, skip, warn=warn))

    def side_messages(self, topics: Container[str] = SIDE_TOPICS, *, warn: bool = True
                      ) -> Iterator[RawMessage]:
        """The messages of the side streams on ``topics`` (default: all), undecoded, in
        write order (:meth:`RawMessage.decode_side` decodes one). The events are still read
        and checked, so a file is accepted or refused as by every other reader."""
        for item in self._messages(True, topics, warn=warn):
            if type(item) is RawMessage and item.is_side:
                yield item

    def events(self, *, warn: bool = True) -> Iterator[ev.Event]:
        """Every event in write order (an unfinished file warns once, at the end)."""
        return cast(Iterator[ev.Event], self._messages(False, (), warn=warn))

    def metadata(self) -> list[tuple[str, dict[str, str]]]:
        """The metadata records (name, values) of the data section, in file order."""
        out: list[tuple[str, dict[str, str]]] = []
        with self._open() as stream:
            self._rewind(stream)
            scanner = Scanner(stream, finished=self.finished)
            try:
                for op, buf, body, end, at in scanner:
                    if op == r.OP_METADATA:
                        try:
                            record = r.parse(op, buf, body, end)
                        except r.Corrupt as exc:
                            raise self._error(f"bad metadata record: {exc}", at) from None
                        assert isinstance(record, r.Metadata)
                        out.append((record.name, record.metadata))
                    elif op == r.OP_DATA_END:
                        break
            except Damaged as exc:
                raise self._error(exc.what, exc.offset) from None
        return out

    def _messages(self, full: bool, skip: Container[str], *, warn: bool,
                  checked: bool = True) -> Iterator[Message | ev.Event | RawMessage]:
        with self._open() as stream:
            self._rewind(stream)
            scanner = Scanner(stream, finished=self.finished if self._seekable else None)
            scanner.known_only = self.profile == PROFILE
            reading = Reading(self, scanner, full, skip)
            try:
                yield from (self._checked(reading.run(), scanner) if checked
                            else reading.run())
            except Damaged as exc:
                raise self._error(exc.what, exc.offset) from None
            except r.Corrupt as exc:  # pragma: no cover - each parse names its record
                raise self._error(str(exc)) from None
            self._done = (scanner.trailing, scanner.skipped)
            self.finished = bool(scanner.finished)
        if self.profile not in (None, PROFILE) and reading.count == 0:
            raise self._error("not a dalog recording: an MCAP file without messages "
                              f"(profile {self.profile!r})")
        if checked and self._check is not None:
            self._check.finish()  # (no session start: no recording, however it ended)
        if warn and (not self.finished or scanner.skipped):
            self._warn()


    def _checked(self, items: Iterator[Message | ev.Event | RawMessage], scanner: Scanner
                 ) -> Iterator[Message | ev.Event | RawMessage]:
        """``items`` with the meaning of each checked (:mod:`dalog.reduce.check`); the
        check is told where the scanner skipped damaged bytes (the warning names them)."""
        check = self._check = StreamCheck(self.name)
        event, derived_topic = check.event, check.derived_topic
        skipped = scanner.skipped
        gaps = 0
        for item in items:
            try:
                if len(skipped) != gaps:
                    gaps = len(skipped)
                    check.gap(*skipped[-1])
                if type(item) is RawMessage:
                    if item.topic in SIDE_TOPICS:
                        pass  # a side stream: beside the protocol, never in it
                    elif item.topic in DERIVED_TOPICS:
                        derived_topic(item.topic)
                    else:  # an input: decoded to be checked (inputs are few and small)
                        event(self._decoded(item))
                elif type(item) is Message:
                    event(item.event)
                else:
                    event(cast(ev.Event, item))
            except ProtocolError as exc:
                if not self.lenient:
                    raise
                check.lenient_past = True
                warnings.warn(ProtocolViolationWarning(
                    f"{exc}; read anyway (--lenient), the rest of the file unchecked"),
                    stacklevel=3)
                yield item
                yield from items
                return
            yield item
        try:
            if len(skipped) != gaps:  # damage after the last message
                check.gap(*skipped[-1])
        except ProtocolError as exc:
            if not self.lenient:
                raise
            warnings.warn(ProtocolViolationWarning(
                f"{exc}; read anyway (--lenient)"), stacklevel=3)

    def _decoded(self, raw: RawMessage) -> ev.Event:
        try:
            return raw.decode().event
        except FileFormatError as exc:
            raise FileFormatError(f"{self.name}: {exc}") from None


def _tell(stream: IO[bytes]) -> int | None:
    try:
        return stream.tell()
    except (OSError, AttributeError, io.UnsupportedOperation):
        return None


def open_recording(source: Source, *, lenient: bool | None = None) -> Recording:
    """Open a recording: its header is read and checked, nothing else yet.

    Parameters
    ----------
    source
        A path, or a binary stream (a pipe is read once: its messages can be iterated
        one time).
    lenient
        Protocol violations are one warning instead of a
        :class:`~dalog.errors.ProtocolError` (default: ``DALOG_LENIENT=1`` in the
        environment, else strict).

    Returns
    -------
    Recording
        Its ``messages()`` and ``events()`` stream the file in write order, checked as they
        come (:mod:`dalog.reduce.check`); ``finished`` and ``trailing_bytes`` say how it
        ended once it has been read. A file that is not a dalog recording is a
        :class:`~dalog.errors.FileFormatError` naming the file and the offset.
    """
    return Recording(source, lenient=lenient)


def iter_messages(source: Source, *, raw_topics: Container[str] = (),
                  lenient: bool | None = None) -> Iterator[Message | RawMessage]:
    """Every message of a recording in write order, streamed; those on ``raw_topics``
    undecoded (:class:`RawMessage`). Warns once, at the end, if it is unfinished."""
    return open_recording(source, lenient=lenient).messages_skipping(raw_topics)


def read_messages(source: Source, *, lenient: bool | None = None) -> Iterator[Message]:
    """Every message of a recording in write order, streamed (warns once, at the end, if
    it is unfinished)."""
    return open_recording(source, lenient=lenient).messages()


def iter_events(source: Source, *, lenient: bool | None = None) -> Iterator[ev.Event]:
    """Every event of a recording in write order, streamed (warns once, at the end, if it
    is unfinished)."""
    return open_recording(source, lenient=lenient).events()


#: The name read_events had before streaming (it streams too).
read_events = iter_events


def session_start(source: Source, *, lenient: bool | None = None) -> ev.SessionStart:
    """The SessionStart that opens a recording: ProtocolError if the first event is not
    one or it is not valid (rule 'start'), FileFormatError if the first event is not one
    when ``lenient`` (a warning first) or if there are no events."""
    recording = open_recording(source, lenient=lenient)
    first = next(recording.messages(warn=False), None)
    if first is None:
        raise FileFormatError(f"{recording.name}: no events, so no session start")
    if not isinstance(first.event, ev.SessionStart):
        raise FileFormatError(
            f"{recording.name}: topic {first.topic}: first event is "
            f"{ev.kind_of(type(first.event))}, not a session start")
    return first.event
