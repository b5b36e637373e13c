"""A live (durable) recording survives its process: SIGKILL loses nothing that was flushed,
Ctrl-C (SIGINT) finishes the file, and recover() makes a crashed file whole again."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

import pytest
from mcap.reader import make_reader

from dalog.events import codec
from dalog.mcap import UnfinishedRecordingWarning, open_recording, read_events, recover

from mcap_crash_writer import crash_event

SCRIPT = Path(__file__).parents[1] / "mcap_crash_writer.py"
RERUN = shutil.which("rerun") or (
    str(Path(sys.executable).with_name("rerun"))
    if Path(sys.executable).with_name("rerun").exists() else None)


def _run_until(path: Path, n: int, *extra: str) -> subprocess.Popen[str]:
    """Start the writer and return once it reports at least n messages flushed."""
    proc = subprocess.Popen([sys.executable, str(SCRIPT), str(path), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    for line in proc.stdout:
        if int(line) >= n:
            return proc
    proc.wait(timeout=30)
    raise AssertionError(f"writer ended early ({proc.returncode}): {proc.stderr.read()}")  # type: ignore[union-attr]


def _assert_prefix(events: Sequence[object], at_least: int) -> None:
    assert len(events) >= at_least
    for i, event in enumerate(events):
        assert event == crash_event(i)[0], f"message {i} differs"


@pytest.mark.parametrize(("n", "extra"), [(3000, ()), (200, ("--fsync",))],
                         ids=["flush", "fsync"])
def test_sigkill_loses_no_flushed_message_and_recover_makes_it_whole(
        tmp_path: Path, n: int, extra: tuple[str, ...]) -> None:
    path = tmp_path / "live.mcap"
    proc = _run_until(path, n, *extra)
    proc.kill()  # SIGKILL: no handler, no with-block, no footer
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL

    rec = open_recording(path)
    assert not rec.finished
    with pytest.warns(UnfinishedRecordingWarning) as caught:
        events = list(read_events(path))
    assert len(caught) == 1 and path.name in str(caught[0].message)
    _assert_prefix(events, n)  # every message reported as written before the kill

    fixed = tmp_path / "fixed.mcap"
    report = recover(path, fixed)
    assert (report.messages, report.trailing_bytes) == (len(events), rec.trailing_bytes)
    assert not report.was_finished
    with open(fixed, "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None
        got = [codec.decode(codec.TYPES_BY_SCHEMA[s.name], m.data)  # type: ignore[union-attr]
               for s, _, m in reader.iter_messages()]  # seeks by the index, log-time order
    assert got == events
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnfinishedRecordingWarning)
        assert list(read_events(fixed)) == events
    if RERUN is None:
        pytest.skip("rerun binary not installed: rerun mcap check not run")
    check = subprocess.run([RERUN, "mcap", "check", str(fixed)], capture_output=True,
                           text=True, timeout=60)
    assert check.returncode == 0, check.stdout + check.stderr


@pytest.mark.parametrize("n", [1, 37, 500])
def test_sigkill_keeps_exactly_what_was_written(tmp_path: Path, n: int) -> None:
    """Killed while idle after n writes (nothing pending in any buffer of the process): the
    file holds exactly those n messages, so each write reached the OS before returning."""
    path = tmp_path / "live.mcap"
    proc = _run_until(path, n, "--stop-at", str(n))
    proc.kill()
    proc.wait(timeout=30)
    with pytest.warns(UnfinishedRecordingWarning):
        events = list(read_events(path))
    assert len(events) == n
    _assert_prefix(events, n)
    assert open_recording(path).trailing_bytes == 0  # nothing half-written either


@pytest.mark.parametrize("n", [1, 700, 6000])
def test_sigint_finishes_the_file(tmp_path: Path, n: int) -> None:
    """Ctrl-C at any moment of a live session leaves a finished, indexed file."""
    path = tmp_path / "live.mcap"
    proc = _run_until(path, n)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        count = sum(1 for _ in reader.iter_messages(log_time_order=False))
    assert count == summary.statistics.message_count
    rec = open_recording(path)
    assert (rec.finished, rec.trailing_bytes) == (True, 0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnfinishedRecordingWarning)
        events = list(rec.events())
    assert len(events) == count
    _assert_prefix(events, n)
