"""RecordingWriter's guarantees: refusals, ordering, closing, Ctrl-C, flushing.

The streams are framing, not meaning (perceptions one after another): files are read
back lenient, the protocol warning filtered (:func:`_events`)."""

from __future__ import annotations

import io
import os
import signal
import warnings
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from dalog import events as ev
from dalog.errors import DalogError, OutputExistsError, ParameterError, ProtocolError
from dalog.mcap import (
    EventValidationError,
    ProtocolViolationWarning,
    RecordingWriter,
    SeqOrderError,
    UnfinishedRecordingWarning,
    WriterClosedError,
    open_recording,
    read_events,
)
from dalog.mcap._source import Source

from interrupting import InterruptingStream, default_sigint  # noqa: F401

MODES = ("durable", "bulk")


def _start(seq: int = 0) -> ev.SessionStart:
    world = ev.World(name="w", objects=("apple",), words=("apple",), particles=("ka",),
                     true_pairs=())
    return ev.SessionStart(rng="dalog.rng.v2",
        seq=seq, turn=0, learner="switching", params={}, seed=1,
                           world=world, participant="p", dalog_version="0")


def _perception(seq: int) -> ev.Perception:
    return ev.Perception(seq=seq, turn=seq, object="apple", source="simulated")


def _events(source: Source) -> list[ev.Event]:
    """The events of a test's file, read lenient (its stream is not a valid session)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ProtocolViolationWarning)
        return list(read_events(source, lenient=True))


def _finished_events(path: Path) -> list[ev.Event]:
    """The events of a file that must be finished: mcap's seeking reader needs the footer."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None
        n = sum(1 for _ in reader.iter_messages(log_time_order=False))
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnfinishedRecordingWarning)
        got = _events(path)
    assert len(got) == n
    return got


@pytest.mark.parametrize("mode", MODES)
def test_refuses_to_overwrite_an_existing_file(tmp_path: Path, mode: str) -> None:
    """An existing path is never clobbered without overwrite=True (one-line error)."""
    path = tmp_path / "x.mcap"
    path.write_bytes(b"precious")
    with pytest.raises(OutputExistsError) as info:
        RecordingWriter(path, mode=mode)  # type: ignore[arg-type]
    assert "\n" not in str(info.value) and str(path) in str(info.value)
    assert path.read_bytes() == b"precious"
    with RecordingWriter(path, mode=mode, overwrite=True) as w:  # type: ignore[arg-type]
        w.write(_start(), 1)
    assert _finished_events(path) == [_start()]


def test_unknown_mode_is_a_parameter_error(tmp_path: Path) -> None:
    with pytest.raises(ParameterError):
        RecordingWriter(tmp_path / "x.mcap", mode="fast")  # type: ignore[arg-type]
    assert not (tmp_path / "x.mcap").exists()


@pytest.mark.parametrize("mode", MODES)
def test_seq_must_strictly_increase(tmp_path: Path, mode: str) -> None:
    """A repeated or smaller seq is refused (ValueError-like DalogError); nothing of it is
    written and the writer goes on."""
    path = tmp_path / "x.mcap"
    with RecordingWriter(path, mode=mode) as w:  # type: ignore[arg-type]
        w.write(_start(0), 1)
        w.write(_perception(5), 2)
        for bad in (5, 3):
            with pytest.raises(SeqOrderError) as info:
                w.write(_perception(bad), 3)
            assert isinstance(info.value, ValueError)
            assert isinstance(info.value, ProtocolError | DalogError)
        w.write(_perception(6), 4)
    assert _finished_events(path) == [_start(0), _perception(5), _perception(6)]


@pytest.mark.parametrize("mode", MODES)
def test_invalid_events_and_log_times_are_refused(tmp_path: Path, mode: str) -> None:
    """The writer never writes what the reader would reject."""
    path = tmp_path / "x.mcap"
    bad_events: list[Any] = [
        ev.Perception(seq=1, turn=1, object="apple", source="camera", confidence=2.0),
        ev.Perception(seq=1, turn=1, object="Apple", source="camera"),
        ev.QSnapshot(seq=1, turn=1, block="motion",
                     states={"ka": {"nod": ev.ActionValue(q=float("nan"), p=0.5)}}),
        ev.World(name="not an event", objects=(), words=(), particles=(), true_pairs=()),
    ]
    with RecordingWriter(path, mode=mode) as w:  # type: ignore[arg-type]
        w.write(_start(), 1)
        for bad in bad_events:
            with pytest.raises(EventValidationError):
                w.write(bad, 2)
        for bad_time in (-1, 2**64, 1.5):
            with pytest.raises(EventValidationError):
                w.write(_perception(1), bad_time)  # type: ignore[arg-type]
        w.write(_perception(1), 2)
    assert _finished_events(path) == [_start(), _perception(1)]


@pytest.mark.parametrize("mode", MODES)
def test_close_twice_is_fine_and_write_after_close_fails(tmp_path: Path, mode: str) -> None:
    path = tmp_path / "x.mcap"
    w = RecordingWriter(path, mode=mode)  # type: ignore[arg-type]
    w.write(_start(), 1)
    w.close()
    size = path.stat().st_size
    w.close()
    assert w.closed and path.stat().st_size == size
    with pytest.raises(WriterClosedError) as info:
        w.write(_perception(1), 2)
    assert isinstance(info.value, DalogError)
    assert _finished_events(path) == [_start()]


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_a_live_file_is_finished_when_the_with_body_raises(
        tmp_path: Path, exc: type[BaseException]) -> None:
    """An exception, or Ctrl-C, in the body still closes a live file with summary and
    index: every event written is kept."""
    path = tmp_path / "x.mcap"
    with pytest.raises(exc), RecordingWriter(path, mode="durable") as w:
        w.write(_start(), 1)
        w.write(_perception(1), 2)
        raise exc
    assert _finished_events(path) == [_start(), _perception(1)]


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_an_interrupted_bulk_file_never_appears_and_the_old_one_stays(
        tmp_path: Path, exc: type[BaseException]) -> None:
    """A bulk output (a replay, a simulation) appears only when complete: an exception or
    Ctrl-C in the body leaves no file, or the old one as it was, and no temporary file."""
    path = tmp_path / "x.mcap"
    with pytest.raises(exc), RecordingWriter(path, mode="bulk") as w:
        w.write(_start(), 1)
        raise exc
    assert os.listdir(tmp_path) == []
    path.write_bytes(b"old output")
    with pytest.raises(exc), RecordingWriter(path, mode="bulk", overwrite=True) as w:
        w.write(_start(), 1)
        raise exc
    assert path.read_bytes() == b"old output"
    assert os.listdir(tmp_path) == ["x.mcap"]


@pytest.mark.usefixtures("default_sigint")
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("at_write", [3, 4, 5, 6, 7])
def test_ctrl_c_inside_a_write_is_deferred_until_the_message_is_complete(
        mode: str, at_write: int) -> None:
    """A SIGINT landing inside mcap's writer must not leave half a record: the message is
    completed, KeyboardInterrupt follows, and the with block finishes a consistent file."""
    stream = InterruptingStream(at_write)
    written: list[ev.Event] = []
    with pytest.raises(KeyboardInterrupt), RecordingWriter(stream, mode=mode) as w:  # type: ignore[arg-type]
        for i, event in enumerate([_start(), *(_perception(s) for s in range(1, 10))]):
            w.write(event, i)
            written.append(event)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    stream.seek(0)
    reader = make_reader(stream)
    summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    stream.seek(0)
    got = _events(io.BytesIO(stream.getvalue()))
    # every message counted in the summary is in the file, and it is the interrupted one too
    assert summary.statistics.message_count == len(got)
    assert got[: len(written)] == written and len(got) in (len(written), len(written) + 1)


def test_durable_mode_flushes_every_group_and_fsyncs_it_once(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """fsync=True syncs after the header and once per group (not per message); the bytes
    of each group are in the file (visible to another reader) as soon as it returns."""
    synced: list[int] = []
    real_fdatasync = os.fdatasync

    def counting_fdatasync(fd: int) -> None:
        synced.append(fd)
        real_fdatasync(fd)

    monkeypatch.setattr(os, "fdatasync", counting_fdatasync)
    path = tmp_path / "x.mcap"
    groups: list[list[ev.Event]] = [[_start()], [_perception(1), _perception(2)],
                                    [_perception(3), _perception(4), _perception(5)]]
    written: list[ev.Event] = []
    with RecordingWriter(path, mode="durable", fsync=True) as w:
        assert len(synced) == 1  # header
        for i, group in enumerate(groups):
            w.write_group([(e, j) for j, e in enumerate(group)])
            written.extend(group)
            assert len(synced) == i + 2
            rec = open_recording(path, lenient=True)
            assert not rec.finished
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ProtocolViolationWarning)
                assert list(rec.events(warn=False)) == written
    assert _finished_events(path) == written


def test_a_stream_target_is_left_open(tmp_path: Path) -> None:
    buf = io.BytesIO()
    with RecordingWriter(buf, mode="bulk") as w:
        w.write(_start(), 1)
    assert not buf.closed
    buf.seek(0)
    assert _events(buf) == [_start()]


def test_fsync_needs_a_real_file() -> None:
    with pytest.raises(ParameterError):
        RecordingWriter(io.BytesIO(), mode="durable", fsync=True)


def _group(first_seq: int) -> list[tuple[ev.Event, int]]:
    return [(_perception(first_seq + i), first_seq + i) for i in range(4)]


@pytest.mark.usefixtures("default_sigint")
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_no_signal_cuts_a_group(signum: int) -> None:
    """A signal that lands while a group is being written (here: inside the stream's
    write) is held until the whole group is written and flushed, then raised."""
    from dalog.run.signals import Terminated, terminate_like_interrupt

    stream = InterruptingStream(at_write=3)
    stream.signum = signum
    writer = RecordingWriter(stream, mode="durable")
    writer.write_group([(_start(), 0)])
    with terminate_like_interrupt(), pytest.raises(KeyboardInterrupt) as info:
        writer.write_group(_group(1))
    assert isinstance(info.value, Terminated) == (signum == signal.SIGTERM)
    assert writer.messages_written == 5
    writer.close()
    got = _events(io.BytesIO(stream.getvalue()))
    assert got == [_start(), *(e for e, _ in _group(1))]


@pytest.mark.parametrize("mode", MODES)
def test_a_group_with_one_invalid_event_writes_nothing_of_it(mode: str) -> None:
    buf = io.BytesIO()
    with RecordingWriter(buf, mode=mode) as w:  # type: ignore[arg-type]
        w.write_group([(_start(), 0)])
        bad = ev.Perception(seq=3, turn=1, object="Apple", source="camera")
        for group in ([(_perception(1), 1), (bad, 2)], [(_perception(2), 1), (_perception(2), 2)],
                      [(_perception(1), 1), (_perception(2), -5)]):
            with pytest.raises(DalogError):
                w.write_group(group)
        assert w.messages_written == 1
        w.write_group(_group(1))
    assert _events(io.BytesIO(buf.getvalue())) == [
        _start(), *(e for e, _ in _group(1))]
