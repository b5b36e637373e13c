"""Faults a recording survives, in real subprocesses: SIGKILL at seeded random points of a
live session, a second writer, an overwrite killed half-way, a file size limit (EFBIG).

Each test names the guarantee: no answered turn lost, a recover that completes, the old
file intact, one line and no traceback."""

from __future__ import annotations

import os
import random
import resource
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

from dalog import events as ev
from dalog.errors import FileFormatError, LockedError, OutputError
from dalog.mcap import (
    RecordingWriter,
    UnfinishedRecordingWarning,
    open_recording,
    read_events,
    recover,
    write_recording,
)
from dalog.replay.files import verify_file

from mcap_live_writer import groups

LIVE = Path(__file__).parents[1] / "mcap_live_writer.py"
KILL_POINTS = 32
TURNS = 60


def _live(path: Path, seed: int, *extra: str) -> subprocess.Popen[str]:
    proc = subprocess.Popen([sys.executable, str(LIVE), str(path), str(seed),
                             "--turns", str(TURNS), *extra],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    assert proc.stdout.readline() == "ready\n", proc.stderr.read()  # type: ignore[union-attr]
    return proc


def _events(path: Path) -> list[ev.Event]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnfinishedRecordingWarning)
        return list(read_events(path))


@pytest.mark.parametrize("point", range(KILL_POINTS))
def test_sigkill_at_a_random_point_loses_no_answered_turn(tmp_path: Path, point: int) -> None:
    """The parent lets the session run k groups, then kills it -9 within the k-th write
    (k and the delay drawn from the seed): every turn the child answered is in the file,
    which reads without error (a torn last group is dropped and reported), and recover
    makes a finished copy of exactly those events that verifies."""
    rng = random.Random(point)
    path = tmp_path / "live.mcap"
    extra = ("--fsync",) if point % 8 == 7 else ()
    proc = _live(path, point, *extra)
    total = len(groups(point, TURNS))
    k = rng.randint(1, total - 1)
    assert proc.stdin is not None and proc.stdout is not None
    proc.stdin.write("\n" * k)
    proc.stdin.flush()
    time.sleep(rng.uniform(0.0, 0.02))
    proc.kill()
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    answered = {int(line.split()[1]) for line in out.splitlines()}

    rec = open_recording(path)
    assert not rec.finished
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            events = list(read_events(path))
        except FileFormatError as exc:
            # killed before its first group: no recording, refused in one line, kept nowhere
            assert "no session start" in str(exc) and not answered, str(exc)
            with pytest.raises(FileFormatError, match="no session start"):
                recover(path, tmp_path / "fixed.mcap")
            assert not (tmp_path / "fixed.mcap").exists()
            return
    caught = [w for w in caught if w.category is UnfinishedRecordingWarning]
    assert len(caught) == 1 and "unfinished" in str(caught[0].message)
    rewarded = {e.turn for e in events if isinstance(e, ev.Reward)}
    assert answered <= rewarded, f"answered turns lost: {sorted(answered - rewarded)}"
    expected = [e for g in groups(point, TURNS) for e, _ in g]
    assert events == expected[:len(events)]  # whole groups, unchanged, in order
    assert rec.skipped == []

    fixed = tmp_path / "fixed.mcap"
    report = recover(path, fixed)
    assert report.messages == len(events) and report.lost == ()
    assert report.trailing_bytes == rec.trailing_bytes
    assert open_recording(fixed).finished
    assert list(read_events(fixed)) == events
    if events:  # killed before the first group: an empty recording, nothing to verify
        assert verify_file(fixed).ok


def test_a_second_writer_is_refused_naming_the_holder(tmp_path: Path) -> None:
    """While a live recording is open, no other writer may touch its file, with or
    without overwrite (--force): live or bulk, a live session, a replay or recover onto
    it. The
    error names the holder's pid; the file is untouched. Once the holder is gone, the
    lock is gone too."""
    path = tmp_path / "live.mcap"
    proc = _live(path, 3, "--hold")
    assert proc.stdin is not None
    proc.stdin.write("\n" * 5)
    proc.stdin.close()
    assert proc.stdout is not None
    while proc.stdout.readline().startswith("answered") is False:
        pass
    time.sleep(0.2)
    before = path.read_bytes()
    other = tmp_path / "other.mcap"
    write_recording(other, [e for g in groups(3, 5) for e in g])
    from dalog import Session

    attempts = [
        lambda: RecordingWriter(path, mode="durable", overwrite=True),
        lambda: RecordingWriter(path, mode="bulk", overwrite=True),
        lambda: recover(other, path, overwrite=True),
        lambda: Session(path, participant="second", overwrite=True),
    ]
    for attempt in attempts:
        with pytest.raises(LockedError) as info:
            attempt()
        assert f"pid {proc.pid}" in str(info.value) and "\n" not in str(info.value)
    cli = subprocess.run([sys.executable, "-m", "dalog", "replay", str(other), "-o",
                          str(path), "--force"], capture_output=True, text=True, timeout=60)
    assert cli.returncode != 0 and f"pid {proc.pid}" in cli.stderr
    assert "Traceback" not in cli.stderr
    assert path.read_bytes() == before
    proc.kill()
    proc.wait(timeout=30)
    with RecordingWriter(path, mode="durable", overwrite=True) as w:
        w.write(*groups(3, 5)[0][0])
    assert len(list(read_events(path))) == 1


_SLOW_OVERWRITE = """
import sys, time
from dalog.mcap import write_recording
from dalog.run.signals import terminate_like_interrupt
from mcap_live_writer import groups

def slow():
    for i, item in enumerate(e for g in groups(1, 400) for e in g):
        if i == 1500:
            print("writing", flush=True)
            time.sleep(60)
        yield item

with terminate_like_interrupt():  # as a dalog command: SIGTERM cleans up like Ctrl-C
    write_recording(sys.argv[1], slow(), overwrite=True)
"""


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_an_overwrite_killed_half_way_leaves_the_old_file(tmp_path: Path, sig: int) -> None:
    """A bulk output (replay --force, simulate --force) is written beside the old file and
    renamed when complete: killed half-way (any signal) the old file is intact and nothing
    finished-looking is left (SIGKILL: at most a hidden .part file; a signal Python sees:
    not even that)."""
    out = tmp_path / "out.mcap"
    write_recording(out, [e for g in groups(2, 20) for e in g])
    before = out.read_bytes()
    proc = subprocess.Popen([sys.executable, "-c", _SLOW_OVERWRITE, str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=Path(__file__).parents[1],
                            env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])})
    assert proc.stdout is not None
    assert proc.stdout.readline() == "writing\n"
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode != 0
    assert out.read_bytes() == before
    left = sorted(p.name for p in tmp_path.iterdir())
    if sig == signal.SIGKILL:
        assert left[-1] == "out.mcap" and all(n.startswith(".out.mcap.") and n.endswith(".part")
                                              for n in left[:-1])
    else:
        assert left == ["out.mcap"], err


def _limit_file_size(limit: int) -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))


_WRITE_UNDER_LIMIT = """
import sys
from dalog.errors import DalogError
from dalog.mcap import RecordingWriter, write_recording
from mcap_live_writer import groups

session = groups(5, 400)
try:
    if sys.argv[2] == "live":
        with RecordingWriter(sys.argv[1], mode="durable") as w:
            for g in session:
                w.write_group(g)
    else:
        write_recording(sys.argv[1], [e for g in session for e in g], overwrite=True)
except DalogError as exc:
    print(exc, file=sys.stderr)
    sys.exit(3)
"""


@pytest.mark.parametrize("mode", ["live", "bulk"])
def test_a_file_size_limit_is_one_line_and_loses_nothing_written(tmp_path: Path,
                                                                 mode: str) -> None:
    """RLIMIT_FSIZE in the child (EFBIG, as a full disk gives ENOSPC): one line, no
    traceback; a live file keeps every whole group written before (it reads, unfinished,
    with nothing skipped); a bulk output leaves the old file and no temporary file."""
    out = tmp_path / "out.mcap"
    if mode == "bulk":
        out.write_bytes(b"the old output")
    proc = subprocess.run([sys.executable, "-c", _WRITE_UNDER_LIMIT, str(out), mode],
                          capture_output=True, text=True, timeout=120,
                          cwd=Path(__file__).parents[1],
                          preexec_fn=lambda: _limit_file_size(60_000),
                          env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])})
    assert proc.returncode == 3, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert "file too large" in proc.stderr and str(out) in proc.stderr
    if mode == "bulk":
        assert out.read_bytes() == b"the old output"
        assert sorted(p.name for p in tmp_path.iterdir()) == ["out.mcap"]
        return
    rec = open_recording(out)
    events = _events(out)
    assert not rec.finished and rec.skipped == [] and rec.trailing_bytes == 0
    expected = [e for g in groups(5, 400) for e, _ in g]
    assert 10 < len(events) < len(expected) and events == expected[:len(events)]
    assert out.stat().st_size <= 60_000


def test_output_errors_name_the_file_in_one_line(tmp_path: Path) -> None:
    """A missing folder is one line naming it, for every kind of writer."""
    stream = [e for g in groups(1, 3) for e in g]
    for mode in ("durable", "bulk"):
        with pytest.raises(OutputError, match="does not exist"):
            write_recording(tmp_path / "no" / "such" / "x.mcap", stream, mode=mode)  # type: ignore[arg-type]
    assert os.listdir(tmp_path) == []
