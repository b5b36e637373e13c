"""A live session: inputs in, the learner's decisions out, every event recorded at once.

:class:`~dalog.record.core.SessionCore` (in its own module) is the pure part: the turn
protocol (which input may come when), sequence numbering and the learner fold. It does no
I/O and reads no clock: the caller passes each input's log time. :class:`Session` joins
it to a durable MCAP writer and a clock; the terminal and line-protocol drivers, and the
CLI, all use :class:`Session`.

The turn protocol is :mod:`dalog.world.protocol`'s (the line protocol and the terminal follow
it); the core asks it whether an input may come now and phrases a refusal for the
operator before it builds the event:

* ``perceive`` begins a turn. It is refused while the previous turn awaits its reward
  (a decision was made but not judged). A second perception in a turn that has no
  utterance yet is refused too: an operator replaces a perception with ``correct``.
* ``hear`` needs a perception in the current turn and no utterance yet; the learner
  decides at once and the decision is returned.
* ``correct`` replaces the current turn's perception or utterance before the reward. If
  the turn already has a decision, the learner decides again on the corrected input
  (``attempt`` + 1) and both decisions stay in the file; the reward judges the last.
* ``reward`` needs a decision in the current turn that has not been judged yet.
* ``undo`` takes back the last reward while the next turn has not begun (before the
  next perception), once per reward: it is recorded as an Undo event (the reward stays in
  the file), the learner returns to its state before that reward, and the turn awaits a
  new reward (corrections allowed).
* ``close`` writes a session end (``completed``, ``operator_quit`` or ``interrupted``);
  a context manager closes with ``interrupted`` when its body raises.

A refused input raises :class:`dalog.errors.ProtocolError` (or a parse/world error) and
records nothing: the session goes on as if it had not been sent. Every input is checked
against its schema (string lengths, names) before the learner sees it.

Faults (decided here): an input and the events derived from it are one group
(:meth:`dalog.mcap.RecordingWriter.write_group`: one chunk, one write, one flush, one sync
with ``fsync``; a torn group is dropped by every reader), computed by the learner and
written inside one :func:`dalog.run.signals.deferred`, so a Ctrl-C or SIGTERM never splits
them (the writer is opened under :func:`dalog.run.signals.deferrable_interrupts`, so that no
writer-local SIGINT handler takes the default one's place); the context manager runs
under :func:`dalog.run.signals.terminate_like_interrupt` (SIGTERM closes the session as
``interrupted``, like Ctrl-C). No process-wide handler outlives a unit or a ``with``.
A failed write (disk full, file too large, I/O error) raises one
:class:`~dalog.errors.StorageError`; the file is cut back to its last whole group and the
session is over: nothing more is written, the file keeps every complete group and reads
as an unfinished recording, and ``close`` only releases it.
"""

from __future__ import annotations

import contextlib
import errno
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Literal

from dalog import events as ev
from dalog.errors import DalogError, StorageError
from dalog.events import side
from dalog.record.core import EndReason, SessionCore, check_input, make_session_start
from dalog.record.media import MediaGate
from dalog.run import fsio, signals
from dalog.world.lexicon import Lexicon, load_lexicon

Listener = Callable[[ev.Event, int], None]

__all__ = ["EndReason", "Listener", "Session", "SessionCore", "check_input",
           "make_session_start"]


def _storage_error(path: Path, exc: OSError, doing: str) -> StorageError:
    """One line for a failed write: the file, what failed and why."""
    name = errno.errorcode.get(exc.errno or 0, "")
    why = exc.strerror or str(exc)
    if isinstance(exc, FileNotFoundError) and doing == "create":
        return StorageError(f"{path}: cannot create it: the folder {path.parent} does not "
                            "exist")
    return StorageError(f"{path}: cannot {doing} it: {why}" + (f" ({name})" if name else ""))


def _open_new(path: Path, overwrite: bool) -> fsio.LiveFile:
    # locked for the session's life: a second writer is refused (naming the recording's
    # pid), even with --force; --force onto a closed file replaces it atomically once the
    # session start is written (dalog/run/fsio.py)
    try:
        return fsio.LiveFile(path, overwrite=overwrite)
    except OSError as exc:
        raise _storage_error(path, exc, "create") from None


class Session:
    """A recorded live session (``with dalog.Session(...) as s: s.perceive(...)``).

    Every event is written to a durable MCAP file the moment it happens: an input and
    its derived events as one group (one chunk, flushed at once; synced once with
    ``fsync``), so a crash loses at most the group being written, never part of one.

    Parameters
    ----------
    path
        The new recording (an existing file is refused unless ``overwrite``; a file
        another session is writing is refused whatever ``overwrite`` says).
    participant
        Who teaches (an id, recorded in the session start).
    learner
        ``"stepwise"`` or ``"switching"`` (docs/MODEL.md).
    params
        The learner's parameters by name; the others take the defaults of docs/MODEL.md.
    seed
        The seed of the learner's draws; None draws a fresh one (recorded in the file and
        in :attr:`seed`).
    experiment, operator, metadata
        Recorded as they are in the session start (metadata: JSON values).
    world, lexicon, lexicon_name
        The objects, words and particles (default: the paper's) and the lexicon that
        parses what is said (default: the built-in romaji/kana/English one).
    overwrite, fsync
        Replace an existing ``path``; sync every group to the disk before returning.
    clock
        Nanoseconds for each event's log time (default: the wall clock).
    listeners
        Called with each event and its log time after it is written (e.g. a live view);
        a listener that fails is reported once on stderr and dropped, never ending the
        session.
    foxglove, foxglove_host
        A port (0: any free one) on which a Foxglove WebSocket server publishes every
        event as it is recorded, bound to ``foxglove_host`` (default 127.0.0.1); needs
        the ``dalog[foxglove]`` extra.
    side_streams
        Schema names of the side streams the session will carry (``dalog.events.side``;
        their channels are then defined in the file's first group). Notes, media status,
        frames and sound may be recorded whatever this says.
    """

    def __init__(
        self, path: str | Path, *, participant: str, learner: str = "stepwise",
        params: Mapping[str, Any] | None = None, seed: int | None = None,
        experiment: str = "", operator: str = "", metadata: Mapping[str, Any] | None = None,
        world: ev.World | None = None, lexicon: Lexicon | None = None,
        lexicon_name: str = "", overwrite: bool = False, fsync: bool = False,
        clock: Callable[[], int] = time.time_ns, listeners: Sequence[Listener] = (),
        foxglove: int | None = None, foxglove_host: str = "127.0.0.1",
        side_streams: Sequence[str] = (),
    ) -> None:
        from dalog.mcap import RecordingWriter

        start = make_session_start(
            learner=learner, participant=participant, params=params, seed=seed,
            experiment=experiment, operator=operator, metadata=metadata, world=world,
            lexicon=lexicon_name)
        self.path = Path(path)
        self._clock = clock
        self._listeners = list(listeners)
        self.core = SessionCore(start, lexicon=lexicon or load_lexicon())
        self._decision_time: int | None = None
        self.gate = MediaGate()
        self._broken: StorageError | None = None
        self._released = False
        self._stream: IO[bytes] | None = None
        self._file: fsio.LiveFile | None = None
        self._signals = contextlib.ExitStack()
        self.foxglove: Any = None
        try:
            # (under deferrable_interrupts: no writer-local SIGINT handler replaces the
            # default one, so every deferred() unit below holds a Ctrl-C)
            with signals.deferrable_interrupts(), signals.deferred():
                self._file = _open_new(self.path, overwrite)
                self._stream = os.fdopen(self._file.fd, "wb", buffering=0, closefd=False)
                try:
                    self._writer = RecordingWriter(self._stream, mode="durable", fsync=fsync,
                                                   side=side_streams)
                except OSError as exc:
                    raise _storage_error(self.path, exc, "write") from None
            if foxglove is not None:
                from dalog.record.foxglove import FoxgloveServer

                self.foxglove = FoxgloveServer(start, port=foxglove, host=foxglove_host)
                self._listeners.insert(0, self.foxglove.on_event)
            self._emit([start])
            with signals.deferred():
                try:  # a path replaced with --force takes the session now (fsio.LiveFile)
                    self._file.commit()
                except OSError as exc:
                    raise _storage_error(self.path, exc, "replace") from None
        except BaseException:
            self._release()
            raise

    def now(self) -> int:
        """The session's clock (ns): the log time an event written now gets."""
        return self._clock()

    @property
    def seed(self) -> int:
        """The seed of the learner's draws (recorded in the session start)."""
        return self.core.start.seed

    # -- plumbing ----------------------------------------------------------------
    def _emit(self, events: Sequence[ev.Event]) -> None:
        """Write ``events`` (an input and what it derived) as one group: one chunk, one
        write, one flush (one sync with ``fsync``), all or nothing; then tell the
        listeners. A failed write ends the session (see the module doc)."""
        now = self._clock()
        with signals.deferred():
            try:
                self._writer.write_group([(e, now) for e in events])
            except OSError as exc:  # the group was cut back: the file ends at the last one
                self._broken = _storage_error(self.path, exc, "write")
                self._release()
                raise self._broken from None
            except BaseException:
                self._broken = StorageError(
                    f"{self.path}: a write failed; the session is over (every complete "
                    "group stays readable)")
                self._release()
                raise
            for e in events:
                if isinstance(e, ev.Decision):
                    self._decision_time = now
            for listener in tuple(self._listeners):
                for e in events:
                    try:
                        listener(e, now)
                    except Exception as exc:  # a live view must never end a session
                        self._listeners.remove(listener)
                        sys.stderr.write(f"dalog: a live listener failed and was dropped: "
                                         f"{type(exc).__name__}: {exc}\n")
                        break

    def _side(self, message: side.Side, now: int | None = None,
              capture: int | None = None) -> int:
        """Write one side-stream message as its own group; returns its log time."""
        with signals.deferred():
            self._live()
            if self.core.closed:
                raise DalogError(f"{self.path}: the session has ended")
            now = self._clock() if now is None else now
            try:
                self._writer.write_side(message, now, capture)
            except OSError as exc:
                self._broken = _storage_error(self.path, exc, "write")
                self._release()
                raise self._broken from None
        return now

    def _live(self) -> None:
        if self._broken is not None:
            raise self._broken

    def _record(self, make: Callable[[], list[ev.Event]]) -> list[ev.Event]:
        """The events ``make`` has the core derive, written: one unit, from the learner's
        step to the last byte, that no signal cuts."""
        with signals.deferred():
            self._live()
            out = make()
            self._emit(out)
        return out

    def _release(self) -> None:
        """Let go of the file and the signal handlers (no more writes)."""
        if self._released:
            return
        self._released = True
        if self._stream is not None:
            with contextlib.suppress(OSError, ValueError):
                self._stream.close()
        if self._file is not None:
            self._file.close()  # the lock (and a replacement never committed)
        writer = getattr(self, "_writer", None)
        if writer is not None and not writer.closed:
            # Its stream is closed, so nothing more reaches the file; closing the writer
            # only lets go of what it holds (its SIGINT guard).
            with contextlib.suppress(Exception):
                writer.close()
        if self.foxglove is not None:
            self.foxglove.stop()
        self._signals.close()

    def add_listener(self, listener: Listener) -> None:
        self._listeners.append(listener)

    @property
    def turn(self) -> int:
        return self.core.turn

    @property
    def closed(self) -> bool:
        return self.core.closed or self._broken is not None

    @property
    def failure(self) -> StorageError | None:
        """The write failure that ended the session, if any."""
        return self._broken

    # -- the API -------------------------------------------------------------------
    def perceive(self, obj: str, *, source: Literal["camera", "operator", "simulated"]
                 = "operator", confidence: float | None = None) -> ev.Perception:
        """The robot sees ``obj``: begins a turn."""
        out = self._record(lambda: self.core.perceive(obj, source, confidence))
        p = out[0]
        assert isinstance(p, ev.Perception)
        return p

    def hear(self, text: str, *, word: str | None = None,
             particle: str | None = None) -> ev.Decision:
        """The person says ``text``; returns the robot's decision (already recorded).

        ``word`` and ``particle`` skip the parser (a robot's own speech recogniser may
        deliver them parsed); ``text`` is then recorded as given, possibly empty.
        """
        out = self._record(lambda: self.core.hear(text, word=word, particle=particle))
        return _decision_of(out)

    def correct(self, *, obj: str | None = None, text: str | None = None,
                reason: str = "") -> ev.Decision | None:
        """Replace this turn's object or utterance; returns the new decision, if any."""
        out = self._record(lambda: self.core.correct(obj=obj, text=text, reason=reason))
        return next((e for e in out if isinstance(e, ev.Decision)), None)

    def reward(self, value: int) -> list[ev.Event]:
        """The person's + (1) or - (-1); returns the learner's derived events."""
        latency = None
        if self._decision_time is not None:
            latency = max(self._clock() - self._decision_time, 0) / 1e9
        out = self._record(lambda: self.core.reward(value, latency_s=latency))
        return out[1:]

    def undo(self, reason: str = "") -> ev.Undo:
        """Take back the last reward while the next turn has not begun (recorded as an
        Undo; the learner returns to its state before that reward). The turn then awaits a
        new reward."""
        out = self._record(lambda: self.core.undo(reason))
        u = out[0]
        assert isinstance(u, ev.Undo)
        return u

    # -- side streams (dalog.events.side): beside the turns, never in a reducer ------
    def note(self, text: str, *, kind: Literal["note", "abort"] = "note",
             client: str = "") -> side.Note:
        """A timestamped note of the experimenter (recorded at once, in this turn)."""
        n = side.Note(turn=self.turn, text=text, kind=kind, client=client)
        self._side(_checked_side(n))
        return n

    def abort(self, reason: str, *, client: str = "") -> None:
        """End the session early: the reason as a note of kind ``abort``, then the
        session end (``operator_quit``)."""
        self.note(reason, kind="abort", client=client)
        self.close("operator_quit")

    def media_status(self, medium: side.Medium, state: side.MediaState, *,
                     device: str = "", encoding: str = "", detail: str = "",
                     client: str = "") -> side.MediaStatus:
        """What became of a camera or microphone (a refusal is recorded; nothing ends)."""
        m = side.MediaStatus(turn=self.turn, medium=medium, state=state, device=device,
                             encoding=encoding, detail=detail, client=client)
        self._side(_checked_side(m))
        return m

    def clock_sync(self, client: str, offset_ns: int, error_bound_ns: int,
                   pings: int) -> None:
        """A page's clock offset (server = page + ``offset_ns``), measured at connect."""
        self._side(_checked_side(side.ClockSync(
            turn=self.turn, client=client, offset_ns=offset_ns,
            error_bound_ns=error_bound_ns, pings=pings)))

    def speech_span(self, start_ns: int, end_ns: int, *, client: str = "") -> None:
        """Where this turn's utterance is in the sound (server clock, ns)."""
        if not 0 <= start_ns <= end_ns:
            raise DalogError(f"a speech span from {start_ns} to {end_ns}: it must start "
                             "at or after 0 and end at or after its start")
        self._side(_checked_side(side.SpeechSpan(
            turn=self.turn, start=side.Timestamp.of(start_ns),
            end=side.Timestamp.of(end_ns), client=client)))

    def frame(self, data: bytes, *, fmt: str = "jpeg", capture_ns: int | None = None
              ) -> int:
        """A camera frame (JPEG bytes, or an encoded video frame of ``fmt``) captured at
        ``capture_ns`` (session clock; default: now), checked against
        :mod:`dalog.record.media`'s bounds; returns its log time."""
        now = self._clock()
        self.gate.frame(data, fmt, now)
        at = now if capture_ns is None else capture_ns
        cls = side.CompressedImage if fmt == "jpeg" else side.CompressedVideo
        return self._side(cls(timestamp=side.Timestamp.of(max(at, 0)), frame_id="camera",
                              data=data, format=fmt), now, max(at, 0))

    def audio(self, data: bytes, *, sample_rate: int, channels: int = 1,
              capture_ns: int | None = None, fmt: str = "pcm-s16") -> int:
        """A block of sound (interleaved little-endian 16-bit samples) whose first sample
        was captured at ``capture_ns`` (session clock; default: now); returns its log
        time."""
        now = self._clock()
        self.gate.audio(data, fmt, sample_rate, channels, now)
        at = max(now if capture_ns is None else capture_ns, 0)
        return self._side(side.RawAudio(timestamp=side.Timestamp.of(at), data=data,
                                        format=fmt, sample_rate=sample_rate,
                                        number_of_channels=channels), now, at)

    @property
    def can_undo(self) -> bool:
        """True while :meth:`undo` would be accepted."""
        return self._broken is None and self.core.can_undo

    def close(self, reason: EndReason = "completed") -> None:
        """End the session and finish the file (idempotent). After a write failure it only
        releases the file, which stays an unfinished, readable recording."""
        if self._released:
            return
        if self._broken is not None or self.core.closed:
            self._release()
            return
        try:
            with signals.deferred():
                self._emit(self.core.end(reason))
                try:
                    self._writer.close()
                    if self._stream is not None:
                        self._stream.close()
                except OSError as exc:
                    self._broken = _storage_error(self.path, exc, "finish")
                    raise self._broken from None
        finally:
            self._release()

    def __enter__(self) -> Session:
        self._signals.enter_context(signals.terminate_like_interrupt())
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close("completed" if exc_type is None else "interrupted")


def _checked_side(message: side.SideMessage) -> side.Side:
    """A dalog side message checked against its schema (string lengths) before writing."""
    import msgspec

    try:
        checked: side.Side = msgspec.json.decode(msgspec.json.encode(message),
                                                 type=type(message))  # type: ignore[assignment]
    except msgspec.ValidationError as exc:
        raise DalogError(f"{side.STREAM_OF[type(message)].topic}: {exc}") from None
    return checked


def _decision_of(events: Sequence[ev.Event]) -> ev.Decision:
    for e in events:
        if isinstance(e, ev.Decision):
            return e
    raise DalogError("the learner made no decision for an utterance")
