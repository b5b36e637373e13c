"""Live sessions survive every fault: signals at random points, bad bytes, full disks.

Protects: SIGKILL/SIGINT/SIGTERM at seeded random points of ``record --jsonl`` and of API
sessions lose no printed decision, print no traceback and leave a file that verifies
(finished after SIGINT/SIGTERM, recoverable and replayable after SIGKILL); the issue's
bad lines end cleanly with an ``error`` and an ``end``; ENOSPC, EFBIG, EIO and a missing
folder give one line, close the session as interrupted with everything so far readable,
and exit non-zero; a kill between an utterance and its decision leaves a file that
verify, recover and replay accept; the API draws a fresh seed by default.
"""

from __future__ import annotations

import errno
import itertools
import json
import os
import resource
import signal
import subprocess
import sys
import warnings
from pathlib import Path
from typing import Any

import pytest
from faults import FAULTS, MODES, run_trial

from dalog import Session
from dalog import events as ev
from dalog.errors import StorageError
from dalog.mcap import open_recording, read_events, recover
from dalog.reduce.fold import derive_groups
from dalog.replay.files import replay_file, verify_file

DALOG = [sys.executable, "-m", "dalog"]
ENV = {**os.environ, "CI": "1", "COLUMNS": "200"}
pytestmark = pytest.mark.filterwarnings("ignore::dalog.mcap.UnfinishedRecordingWarning")


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("fault", list(FAULTS))
def test_a_signal_at_a_random_point_loses_nothing_answered(
        tmp_path: Path, mode: str, fault: str) -> None:
    """Five seeded points per (mode, fault): 30 trials."""
    cut = 0
    for seed in range(5):
        outcome = run_trial(mode, fault, 1000 + seed, tmp_path)
        assert outcome.problems == [], outcome
        assert outcome.lost == 0 and not outcome.traceback and not outcome.hang
        cut += outcome.cut
    assert cut >= 3  # the faults really cut sessions (a 400-turn session outlasts most delays)


def _run(stdin: bytes, *args: str, preexec: object = None) -> subprocess.CompletedProcess[bytes]:
    return subprocess.run([*DALOG, "record", "--jsonl", *args], input=stdin,
                          capture_output=True, env=ENV, timeout=120,
                          preexec_fn=preexec)  # type: ignore[arg-type]


def _replies(proc: subprocess.CompletedProcess[bytes]) -> list[dict[str, object]]:
    return [json.loads(line) for line in proc.stdout.splitlines()]


@pytest.mark.parametrize("bad", [
    b"\xff", b"\x00\x00", b"[" * 100_000, b"1" * 1_000_000,
    b'{"type":"utterance","text":"' + b"x" * 3_000_000 + b'"}',
    b'{"type":"perception","object":"apple","confidence":"\xc3\x28"}',
], ids=["invalid-utf8", "nul", "nested-1e5", "digits-1e6", "line-3MB", "bad-utf8-in-string"])
def test_the_issues_bad_lines_end_cleanly_with_an_error_and_an_end(
        tmp_path: Path, bad: bytes) -> None:
    f = tmp_path / "a.mcap"
    proc = _run(bad + b'\n{"type":"end"}\n', "-o", str(f), "-p", "X")
    assert proc.returncode == 0 and b"Traceback" not in proc.stderr, proc.stderr
    out = _replies(proc)
    assert [o["type"] for o in out] == ["ready", "error", "end"]
    assert out[1]["line"] == 1 and out[2]["reason"] == "completed"
    assert verify_file(f).ok and open_recording(f).finished


def test_the_session_goes_on_after_every_bad_line(tmp_path: Path) -> None:
    f = tmp_path / "on.mcap"
    lines = [b'{"type":"perception","object":"apple"}', b"\xff\xfe", b"[" * 100_000,
             b'{"type":"utterance","text":"ringo da yo"}', b"9" * 1_000_000,
             b'{"type":"reward","value":1}', b'{"type":"undo"}', b'{"type":"undo"}',
             b'{"type":"reward","value":-1}', b'{"type":"end"}']
    proc = _run(b"\n".join(lines) + b"\n", "-o", str(f), "-p", "X", "--seed", "1")
    assert proc.returncode == 0, proc.stderr
    out = _replies(proc)
    assert [(o["type"], o.get("line")) for o in out] == [
        ("ready", None), ("error", 2), ("error", 3), ("decision", None), ("error", 5),
        ("undone", None), ("error", 8), ("end", None)]
    assert out[-1]["turns"] == 1
    events = list(read_events(f))
    assert [e.value for e in events if isinstance(e, ev.Reward)] == [1, -1]
    assert verify_file(f).ok


def _limit_file_size(size: int) -> object:
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))
    return limit


def _turns(n: int) -> bytes:
    return b"".join(b'{"type":"perception","object":"apple"}\n'
                    b'{"type":"utterance","text":"ringo da yo"}\n'
                    b'{"type":"reward","value":1}\n' for _ in range(n))


def test_a_file_too_large_ends_the_session_in_one_line_keeping_what_was_written(
        tmp_path: Path) -> None:
    f = tmp_path / "big.mcap"
    proc = _run(_turns(300), "-o", str(f), "-p", "X", preexec=_limit_file_size(40_000))
    assert proc.returncode == 1
    err = proc.stderr.decode()
    assert err.count("\n") == 1 and "File too large" in err and "Traceback" not in err
    out = _replies(proc)
    fatal = [o for o in out if o.get("fatal")]
    assert len(fatal) == 1 and "EFBIG" in str(fatal[0]["message"])
    assert out[-1]["type"] == "end" and out[-1]["reason"] == "interrupted"
    decisions = [o for o in out if o["type"] == "decision"]
    events = {e.seq: e for e in read_events(f)}
    assert decisions and all(isinstance(events.get(d["seq"]), ev.Decision)  # type: ignore[arg-type]
                             for d in decisions)
    v = verify_file(f)
    assert v.ok and not v.finished
    fixed = tmp_path / "fixed.mcap"
    recover(f, fixed)
    assert verify_file(fixed).ok


def test_a_full_disk_and_a_missing_folder_are_one_line(tmp_path: Path) -> None:
    full = _run(_turns(2), "-o", "/dev/full", "-p", "X", "--force")
    assert full.returncode != 0 and full.stderr.decode().count("\n") == 1
    assert b"No space left on device" in full.stderr and b"Traceback" not in full.stderr
    missing = tmp_path / "no" / "such" / "folder" / "x.mcap"
    proc = _run(_turns(1), "-o", str(missing), "-p", "X")
    assert proc.returncode != 0 and b"Traceback" not in proc.stderr
    assert proc.stderr.decode().strip() == (
        f"dalog: error: {missing}: cannot create it: the folder {missing.parent} does not "
        "exist")


def test_an_io_error_mid_group_cuts_the_group_and_closes_the_session(
        tmp_path: Path) -> None:
    """The disk fails 300 bytes into the reward's group (EIO; those bytes already on disk,
    more than the reward's own message): no part of the group stays. The file is cut back
    to the decision's group, the session is over (one line) and the file verifies as
    unfinished. (Written a message at a time, the reward would stay without its
    snapshots.)"""
    f = tmp_path / "eio.mcap"
    c = itertools.count(1, 1)
    s = Session(f, participant="E", seed=5, clock=lambda: next(c))
    s.perceive("apple")
    s.hear("ringo da yo")
    sink = s._writer._sink
    real = sink._out
    budget = [300]

    def failing(data: bytes) -> None:
        if len(data) > budget[0]:
            real(data[: budget[0]])  # what fits reaches the file
            raise OSError(errno.EIO, "Input/output error")
        budget[0] -= len(data)
        real(data)

    sink._out = failing
    with pytest.raises(StorageError, match=r"eio.mcap: cannot write it: Input/output error"):
        s.reward(1)
    assert s.closed and s.failure is not None
    with pytest.raises(StorageError):
        s.perceive("banana")  # the session is over
    s.close("completed")  # releases the file only
    v = verify_file(f)
    assert v.ok and not v.finished
    assert [type(e) for e in read_events(f)][-3:] == [ev.Perception, ev.Utterance,
                                                      ev.Decision]
    assert open_recording(f).trailing_bytes == 0  # cut back: no torn group left


def test_one_group_is_one_write_and_one_sync(tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    """With fsync, an input and its derived events (a reward and its three snapshots) cost
    one write and one sync, not one per message (issue 13.4)."""
    f = tmp_path / "g.mcap"
    c = itertools.count(1, 1)
    syncs: list[int] = []
    real_sync = os.fdatasync
    monkeypatch.setattr(os, "fdatasync", lambda fd: (syncs.append(fd), real_sync(fd))[1])
    with Session(f, participant="G", seed=4, clock=lambda: next(c), fsync=True) as s:
        s.perceive("apple")
        s.hear("ringo da yo")
        writes: list[int] = []
        sink = s._writer._sink
        real = sink._out
        sink._out = lambda data: (writes.append(len(data)), real(data))[1]
        before = len(syncs)
        derived = s.reward(1)
        assert len(derived) == 3 and len(writes) == 1 and len(syncs) - before == 1
    assert verify_file(f).ok


def test_sigterm_closes_an_api_session_like_ctrl_c(tmp_path: Path) -> None:
    f = tmp_path / "t.mcap"
    code = (f"from dalog import Session\nimport os, signal\n"
            f"with Session({str(f)!r}, participant='T') as s:\n"
            f"    s.perceive('apple'); s.hear('ringo da yo'); s.reward(1)\n"
            f"    print('go', flush=True)\n"
            f"    s.perceive('banana'); os.kill(os.getpid(), signal.SIGTERM)\n"
            f"    s.hear('banana da yo')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=ENV, timeout=60)
    assert proc.returncode != 0 and "Terminated" in proc.stderr
    events = list(read_events(f))
    end = events[-1]
    assert isinstance(end, ev.SessionEnd) and end.reason == "interrupted" and end.turns == 1
    assert open_recording(f).finished and verify_file(f).ok


def test_a_kill_between_an_utterance_and_its_decision_leaves_a_file_every_reader_accepts(
        tmp_path: Path) -> None:
    f = tmp_path / "cut.mcap"
    c = itertools.count(1, 1)
    with Session(f, participant="K", seed=9, clock=lambda: next(c)) as s:
        for _ in range(3):
            s.perceive("apple")
            s.hear("ringo da yo")
            s.reward(1)
    events = list(read_events(f))
    last_utterance = max(i for i, e in enumerate(events) if isinstance(e, ev.Utterance))
    cut = tmp_path / "cut-prefix.mcap"
    from dalog.mcap import write_recording

    # the file as a SIGKILL right after the utterance leaves it, once recovered
    write_recording(cut, [(e, e.seq + 1) for e in events[:last_utterance + 1]], mode="bulk")
    v = verify_file(cut)
    assert v.ok and not v.finished and v.cut_before == "decision of turn 3"
    out = tmp_path / "replayed.mcap"
    summary = replay_file(cut, out)
    assert summary.open_input == f"utterance at turn 3 (seq {events[last_utterance].seq})"
    assert summary.turns == 2 and verify_file(out).ok
    groups, tally = derive_groups(read_events(cut), forced=True)
    kept = [g[0] for g in groups]
    assert isinstance(kept[-1], ev.Perception) and kept[-1].turn == 3
    assert isinstance(tally.open_input, ev.Utterance) and tally.open_input.turn == 3


def test_the_api_draws_a_fresh_seed_by_default_and_records_it(tmp_path: Path) -> None:
    seeds = set()
    for i in range(3):
        f = tmp_path / f"s{i}.mcap"
        with Session(f, participant="R") as s:
            seeds.add(s.seed)
        start = next(read_events(f))
        assert isinstance(start, ev.SessionStart) and start.seed == s.seed
        assert 0 <= s.seed < 2**53
    assert len(seeds) == 3


def test_a_failing_listener_is_dropped_and_the_session_goes_on(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    seen: list[ev.Event] = []

    def broken(e: ev.Event, t: int) -> None:
        raise RuntimeError("viewer gone")

    c = itertools.count(1, 1)
    with Session(tmp_path / "l.mcap", participant="L", seed=1, clock=lambda: next(c),
                 listeners=[broken, lambda e, t: seen.append(e)]) as s:
        s.perceive("apple")
        s.hear("ringo da yo")
    assert "viewer gone" in capfd.readouterr().err
    assert [type(e) for e in seen] == [ev.SessionStart, ev.Perception, ev.Utterance,
                                       ev.Decision, ev.SessionEnd]


def test_ctrl_c_inside_a_reward_group_waits_for_the_group(tmp_path: Path) -> None:
    """A SIGINT raised while the reward's group is being written lands after it."""
    from dalog.mcap import _writer as mcap_writer

    f = tmp_path / "g.mcap"
    c = itertools.count(1, 1)
    real = mcap_writer.RecordingWriter._live_group

    def live_group(self: mcap_writer.RecordingWriter, prepared: list[Any]) -> None:
        if any(isinstance(p[0], ev.Reward) for p in prepared):
            signal.raise_signal(signal.SIGINT)  # arrives before a byte of it is written
        real(self, prepared)

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt), Session(
                f, participant="G", seed=2, clock=lambda: next(c)) as s:
            s.perceive("apple")
            s.hear("ringo da yo")
            mcap_writer.RecordingWriter._live_group = live_group  # type: ignore[method-assign]
            try:
                s.reward(1)
            finally:
                mcap_writer.RecordingWriter._live_group = real  # type: ignore[method-assign]
    finally:
        signal.signal(signal.SIGINT, previous)
    events = list(read_events(f))
    assert [type(e) for e in events][-5:] == [ev.Reward] + [ev.QSnapshot] * 3 + [
        ev.SessionEnd]
    assert verify_file(f).ok


def test_the_fault_harness_would_see_a_lost_decision(tmp_path: Path) -> None:
    """The harness's check can fail: a decision printed but not in the file is counted."""
    from faults import Outcome, _check_file

    f = tmp_path / "x.mcap"
    c = itertools.count(1, 1)
    with Session(f, participant="H", seed=3, clock=lambda: next(c)) as s:
        s.perceive("apple")
        d = s.hear("ringo da yo")
    out = Outcome(mode="api", fault="SIGINT", seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _check_file(out, f, [{"type": "decision", "seq": d.seq + 50, "turn": 1,
                              "motion": d.motion, "speech": d.speech}], tmp_path)
    assert out.lost == 1 and out.problems
    # the terminal's lines carry no seq: matched by turn, motion and speech
    other = "shake" if d.motion != "shake" else "nod"
    out = Outcome(mode="terminal", fault="SIGINT", seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _check_file(out, f, [{"type": "decision", "turn": 1, "motion": d.motion,
                              "speech": d.speech},
                             {"type": "decision", "turn": 1, "motion": other,
                              "speech": d.speech},
                             {"type": "decision", "turn": 2, "motion": d.motion,
                              "speech": d.speech}], tmp_path)
    assert out.decisions == 3 and out.lost == 2
