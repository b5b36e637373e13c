"""Recordings on disk into rerun: .rrd files, a server, or the native viewer.

* One rerun recording per session: rerun shows one recording of an .rrd, so
  :func:`save_each` writes one .rrd per session into a folder; :func:`save` writes one
  session (and, with ``compare``, a second one overlaid under ``/compare``) to one file.
* Bounded memory whatever the length of a recording: a file's events are never held,
  they are streamed from the file twice (:class:`FileMessages`): once for the layout
  the blueprint needs before anything is sent, once folded and sent a block of turns at
  a time (:func:`~dalog.view._recording.log_session`). Many files: one session at a
  time per process.
* The .rrd footer (rerun's manifest of every chunk, for random access) is written for
  sessions of up to :data:`FOOTER_TURNS` turns. rerun keeps the metadata of every chunk
  sent to a file until it writes the footer at the close (~90 chunks, one per entity, a
  block): at 10^6 turns a peak of 342 MB with the footer, 276 MB without. A longer
  session's .rrd has no footer (still a valid .rrd, read whole by the viewer as any;
  ``rerun rrd optimize`` adds one), so that its view is written in the memory of a
  short one.
* Every .rrd is written to a temporary file beside its target and renamed, and every
  target is checked before the first is written: a failure leaves no half-written file
  and overwrites nothing.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import rerun as rr

from dalog import events as ev
from dalog.errors import DalogError, OutputExistsError
from dalog.run import fsio
from dalog.run.folders import output_folder
from dalog.run.parallel import Executor, make_executor
from dalog.run.progress import describe_files
from dalog.view._blueprint import blueprint
from dalog.view._media import has_media, log_media
from dalog.view._recording import Message, log_session, new_recording, recording_name
from dalog.view.layout import Layout, of_messages
from dalog.view.style import TextMode


class FileMessages:
    """A recording's messages, read anew from the file by every iteration (never held).

    ``first``: its first message. An unfinished file warns once (on the first pass)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._passes = 0
        self.turns: int | None = None  # its Perceptions, once a pass has read them all
        first = next(self._read(warn=False), None)
        if first is None:
            raise DalogError(f"{path}: no events to show")
        self.first: Message = first

    def _read(self, *, warn: bool) -> Iterator[Message]:
        from dalog.mcap import open_recording

        turns = 0
        for m in open_recording(self.path).messages(warn=warn):
            if isinstance(m.event, ev.Perception):
                turns += 1
            yield m.event, m.log_time_ns
        self.turns = turns

    def __iter__(self) -> Iterator[Message]:
        self._passes += 1
        return self._read(warn=self._passes == 1)


@dataclass(frozen=True)
class SessionInput:
    """One session to show: its name (the file) and its messages (a list, or a file's
    :class:`FileMessages`, streamed)."""

    file: str
    messages: Sequence[Message] | FileMessages

    @property
    def start(self) -> ev.SessionStart | None:
        msgs = self.messages
        if isinstance(msgs, FileMessages):
            first: ev.Event | None = msgs.first[0]
        else:
            first = msgs[0][0] if msgs else None
        return first if isinstance(first, ev.SessionStart) else None


def read_session(path: str | Path) -> SessionInput:
    """A recording to show, its messages streamed from the file whenever they are
    iterated (``dalog.mcap``); DalogError on a missing or empty file."""
    p = Path(path)
    if not p.exists():
        raise DalogError(f"{p}: no such file")
    return SessionInput(p.name, FileMessages(p))  # (a file that is not a regular one: refused)


#: Sessions of more turns are saved without the .rrd footer (see the module doc).
FOOTER_TURNS = 100_000


def turns_of(session: SessionInput) -> int:
    """The Perceptions of a session (a file's: counted by a pass over it, else read)."""
    msgs = session.messages
    if isinstance(msgs, FileMessages):
        if msgs.turns is None:
            for _ in msgs:
                pass
        assert msgs.turns is not None
        return msgs.turns
    return sum(isinstance(e, ev.Perception) for e, _ in msgs)


def with_footer(session: SessionInput, compare: SessionInput | None = None) -> bool:
    """Whether the .rrd of ``session`` gets rerun's footer (at most FOOTER_TURNS turns)."""
    return turns_of(session) + (turns_of(compare) if compare else 0) <= FOOTER_TURNS


def compare_role(session: SessionInput) -> str:
    """``replay`` for a replayed recording (its metadata says so), else ``compare``."""
    start = session.start
    return "replay" if start is not None and "replay" in start.metadata else "compare"


def layout_of(session: SessionInput, compare: SessionInput | None = None) -> Layout:
    """The layout of a session (with its compared session, if any)."""
    lay = of_messages(session.messages)
    msgs = session.messages
    lay.media = isinstance(msgs, FileMessages) and has_media(msgs.path)
    if compare is not None:
        lay.merge(of_messages(compare.messages))
        lay.compare = compare_role(compare)
    return lay


def log_into(rec_factory: Callable[[str], rr.RecordingStream], session: SessionInput,
             compare: SessionInput | None, mode: TextMode) -> None:
    """Log ``session`` (and ``compare`` under /compare) into a new recording."""
    rec = rec_factory(recording_name(session.start, session.file, mode))
    log_session(rec, session.messages, file=session.file, mode=mode)
    if isinstance(session.messages, FileMessages) and has_media(session.messages.path):
        log_media(rec, session.messages.path)
    if compare is not None:
        log_session(rec, compare.messages, file=compare.file, mode=mode,
                    role=compare_role(compare))
    rec.flush()
    rec.disconnect()


def write_rrd(out: Path, session: SessionInput, *, compare: SessionInput | None = None,
              mode: TextMode = TextMode.native) -> Path:
    """One recording (blueprint inside) in ``out``, written atomically."""
    bp = blueprint([layout_of(session, compare)])  # (a pass over the files: turns known)
    footer = with_footer(session, compare)
    with fsio.atomic_path(out, overwrite=True) as tmp:  # (--force checked by the caller)
        def to_file(name: str) -> rr.RecordingStream:
            rec = new_recording(name)
            rec.save(str(tmp), default_blueprint=bp, write_footer=footer)
            return rec

        log_into(to_file, session, compare, mode)
    return out


def _check_target(out: Path, inputs: Iterable[str | Path], overwrite: bool) -> None:
    if any(Path(i).resolve() == out.resolve() for i in inputs):
        raise OutputExistsError(f"{out}: is one of the inputs")
    if out.is_dir():
        raise OutputExistsError(f"{out}: is a directory (a folder target ends with '/')")
    if out.exists() and not overwrite:
        raise OutputExistsError(f"{out}: exists (use --force to overwrite it)")


def save(sessions: Sequence[SessionInput], out: str | Path, *, overwrite: bool = False,
         inputs: Sequence[str | Path] = (), compare: SessionInput | None = None,
         mode: TextMode = TextMode.native) -> Path:
    """Write one session (``compare``: overlaid) to the .rrd ``out``, blueprint inside.

    Several sessions go to a folder (:func:`save_each`): an .rrd holding several
    recordings shows only one of them.
    """
    out = Path(out)
    if not sessions:
        raise DalogError("nothing to save: no sessions")
    if len(sessions) > 1:
        raise DalogError(f"{len(sessions)} sessions into one .rrd: rerun shows one recording "
                         f"of a file; save them into a folder instead (--save DIR/)")
    if out.suffix != ".rrd":
        raise DalogError(f"{out}: the output must be an .rrd file (or a folder ending '/')")
    fsio.check_output(out, overwrite=True)  # (its folder must exist; --force: below)
    _check_target(out, inputs, overwrite)
    return write_rrd(out, sessions[0], compare=compare, mode=mode)


def targets_in(folder: Path, paths: Sequence[Path]) -> list[Path]:
    """``folder/<stem>.rrd`` per input; DalogError when two inputs share a stem."""
    out = [folder / f"{Path(p).stem}.rrd" for p in paths]
    seen: dict[Path, Path] = {}
    for src, dst in zip(paths, out, strict=True):
        if dst in seen:
            raise DalogError(f"{seen[dst]} and {src} would both be saved as {dst}")
        seen[dst] = src
    return out


#: Sessions a worker process writes before a fresh one replaces it: rerun keeps every
#: recording stream of a process (and ~2-7 MB with it) until the process exits.
RECYCLE = 24


def _executor(jobs: int | None, tasks: int) -> Executor:
    """This process for one session; else worker processes replaced every RECYCLE."""
    if tasks <= 1:
        return make_executor(1)
    return make_executor(jobs, max_tasks_per_child=RECYCLE)


def _write_task(task: tuple[str, str, str | None, str]) -> str:
    """One .rrd of :func:`save_each` (a picklable task for a worker process)."""
    src, dst, compare, mode = task
    write_rrd(Path(dst), read_session(src), mode=TextMode(mode),
              compare=read_session(compare) if compare is not None else None)
    return dst


def save_each(paths: Sequence[Path], folder: str | Path, *, overwrite: bool = False,
              compare: Path | None = None, mode: TextMode = TextMode.native,
              advance: Callable[[int], None] | None = None, jobs: int | None = 1
              ) -> list[Path]:
    """One .rrd per recording into ``folder`` (``<stem>.rrd``); every target is checked
    first. ``jobs`` worker processes (:func:`dalog.run.parallel.make_executor`; None: every
    core) each hold one session at a time."""

    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputExistsError(f"{folder}: exists and is not a folder")
    targets = targets_in(folder, paths)
    existing = [t for t in targets if t.exists()]
    if existing and not overwrite:
        raise OutputExistsError(f"{describe_files(existing)}: exist (use --force to "
                                "overwrite them)")
    for t in targets:
        _check_target(t, [*paths, *([compare] if compare else [])], True)
    for src in paths:
        if not Path(src).is_file():
            raise DalogError(f"{src}: no such file")
    output_folder(folder)
    tasks = [(str(s), str(d), str(compare) if compare is not None else None, mode.value)
             for s, d in zip(paths, targets, strict=True)]
    executor = _executor(jobs, len(tasks))
    try:
        for _ in executor.map(_write_task, tasks):
            if advance is not None:
                advance(1)
    finally:
        executor.close()
    return targets


def _stream_task(task: tuple[str, str, str | None, str, Layout]) -> str:
    """Log one recording into the server at ``url`` (a task for a worker process)."""
    url, src, compare, mode, lay = task
    bp = blueprint([lay])

    def to_server(name: str) -> rr.RecordingStream:
        rec = new_recording(name)
        rec.connect_grpc(url, default_blueprint=bp)
        return rec

    log_into(to_server, read_session(src),
             read_session(compare) if compare is not None else None, TextMode(mode))
    return src


def stream_into(url: str, paths: Sequence[Path], *, compare: Path | None = None,
                mode: TextMode = TextMode.native,
                advance: Callable[[int], None] | None = None, jobs: int | None = 1) -> int:
    """Log every recording into the server or viewer at ``url`` from ``jobs`` worker
    processes, one session at a time each.

    The blueprint (for application ``dalog``, shared by its recordings) is the merged
    layout of the sessions' starts. Returns the number of sessions sent.
    """
    from dalog.mcap import session_start
    from dalog.view.layout import merged, of_start

    lays = [of_start(session_start(p)) for p in paths]
    if compare is not None:
        other = read_session(compare)
        lays.append(layout_of(other))
        lays[-1].compare = compare_role(other)
    lay = merged(lays)
    tasks = [(url, str(p), str(compare) if compare is not None else None, mode.value, lay)
             for p in paths]
    executor = _executor(jobs, len(tasks))
    try:
        for _ in executor.map(_stream_task, tasks):
            if advance is not None:
                advance(1)
    finally:
        executor.close()
    return len(paths)
