"""One writer per live recording, and ``--force`` that never destroys a recording, with
real ``dalog record`` processes.

Protects (issue 12.3, 12.4): a second ``dalog record`` onto a path a live session holds is
refused, with or without ``--force``, in one line naming the holder's pid, and the first
session's file is untouched and completes; ``--force`` onto a closed recording replaces
it atomically (the old file's inode is never emptied: a hard link keeps the old session;
a new session that fails before its start is written leaves the old file as it was and
no temporary file); two ``--force`` sessions started at once onto one path: exactly one
records, the other is refused naming it.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

from dalog import events as ev
from dalog.mcap import UnfinishedRecordingWarning, open_recording, read_events
from dalog.replay.files import verify_file

DALOG = [sys.executable, "-m", "dalog"]
ENV = {**os.environ, "CI": "1", "COLUMNS": "200"}
TURN = (b'{"type":"perception","object":"apple"}\n'
        b'{"type":"utterance","text":"ringo da yo"}\n')


def _record(path: Path, participant: str, *extra: str,
            preexec: object = None) -> subprocess.Popen[bytes]:
    return subprocess.Popen([*DALOG, "record", "--jsonl", "-o", str(path), "-p", participant,
                             "--seed", "1", *extra], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV,
                            preexec_fn=preexec)  # type: ignore[arg-type]


def _reply(proc: subprocess.Popen[bytes]) -> dict[str, object]:
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line, proc.stderr.read() if proc.stderr else b""
    out: dict[str, object] = json.loads(line)
    return out


def _send(proc: subprocess.Popen[bytes], data: bytes) -> None:
    assert proc.stdin is not None
    proc.stdin.write(data)
    proc.stdin.flush()


def _finish(proc: subprocess.Popen[bytes]) -> tuple[int, list[dict[str, object]], str]:
    out, err = proc.communicate(b'{"type":"end"}\n', timeout=60)
    return (proc.returncode, [json.loads(line) for line in out.splitlines()],
            err.decode())


def _no_temporary_files(folder: Path) -> None:
    assert not [p.name for p in folder.iterdir() if p.name.endswith(".part")]


@pytest.mark.parametrize("force", [False, True], ids=["plain", "force"])
def test_a_second_record_onto_a_live_path_is_refused_naming_the_holder(
        tmp_path: Path, force: bool) -> None:
    path = tmp_path / "live.mcap"
    first = _record(path, "A")
    assert _reply(first)["type"] == "ready"
    _send(first, TURN)
    assert _reply(first)["type"] == "decision"
    _send(first, b'{"type":"reward","value":1}\n' + TURN)
    assert _reply(first)["type"] == "decision"  # the reward before it is written
    before = path.read_bytes()

    second = subprocess.run([*DALOG, "record", "--jsonl", "-o", str(path), "-p", "B",
                             *(["--force"] if force else [])], input=b'{"type":"end"}\n',
                            capture_output=True, env=ENV, timeout=60)
    err = second.stderr.decode()
    assert second.returncode != 0 and second.stdout == b""
    assert err.count("\n") == 1 and "Traceback" not in err
    assert f"{path}: is being recorded by pid {first.pid}" in err
    assert path.read_bytes() == before
    _no_temporary_files(tmp_path)

    _send(first, b'{"type":"reward","value":-1}\n')
    code, replies, err = _finish(first)
    assert code == 0, err
    assert replies[-1]["type"] == "end" and replies[-1]["reason"] == "completed"
    assert replies[-1]["turns"] == 2
    start = next(read_events(path))
    assert isinstance(start, ev.SessionStart) and start.participant == "A"
    assert verify_file(path).ok and open_recording(path).finished


def _closed_recording(path: Path, participant: str) -> bytes:
    proc = subprocess.run([*DALOG, "record", "--jsonl", "-o", str(path), "-p", participant],
                          input=TURN + b'{"type":"reward","value":1}\n{"type":"end"}\n',
                          capture_output=True, env=ENV, timeout=60)
    assert proc.returncode == 0, proc.stderr
    return path.read_bytes()


def test_force_replaces_a_closed_recording_without_emptying_it(tmp_path: Path) -> None:
    """The old file's inode is never written: a hard link to it keeps the old session
    whole, and the path holds either the old session or the new one with its start."""
    path, link = tmp_path / "s.mcap", tmp_path / "backup.mcap"
    old = _closed_recording(path, "OLD")
    os.link(path, link)
    proc = _record(path, "NEW", "--force")
    assert _reply(proc)["type"] == "ready"
    assert link.read_bytes() == old  # the old inode untouched while the new one records
    assert not os.path.samefile(path, link)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnfinishedRecordingWarning)
        start = next(read_events(path))  # the new session is there from its start on
    assert isinstance(start, ev.SessionStart) and start.participant == "NEW"
    _send(proc, TURN)
    assert _reply(proc)["type"] == "decision"
    code, _, err = _finish(proc)
    assert code == 0, err
    assert link.read_bytes() == old
    assert verify_file(path).ok and next(read_events(path)).participant == "NEW"  # type: ignore[attr-defined]
    _no_temporary_files(tmp_path)


def _file_size_limit(size: int) -> object:
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))
    return limit


def test_a_force_that_fails_before_its_session_starts_leaves_the_old_file(
        tmp_path: Path) -> None:
    """A new session that cannot write its start (here: a file size limit, EFBIG) leaves
    the recording it was to replace exactly as it was, and no temporary file."""
    path = tmp_path / "s.mcap"
    old = _closed_recording(path, "OLD")
    proc = _record(path, "NEW", "--force", preexec=_file_size_limit(500))
    code, replies, err = _finish(proc)
    assert code != 0 and replies == []
    assert err.count("\n") == 1 and "File too large" in err and "Traceback" not in err
    assert path.read_bytes() == old
    _no_temporary_files(tmp_path)


def test_two_forced_sessions_started_at_once_one_records_the_other_is_refused(
        tmp_path: Path) -> None:
    path = tmp_path / "s.mcap"
    _closed_recording(path, "OLD")
    for attempt in range(4):
        procs = [_record(path, f"P{i}", "--force") for i in range(2)]
        assert procs[0].stdout is not None and procs[1].stdout is not None
        firsts = [p.stdout.readline() for p in procs]  # type: ignore[union-attr]
        ready = [i for i, line in enumerate(firsts) if b'"ready"' in line]
        assert len(ready) == 1, (attempt, firsts)
        winner, loser = procs[ready[0]], procs[1 - ready[0]]
        _, err = loser.communicate(timeout=60)
        assert loser.returncode != 0 and f"pid {winner.pid}" in err.decode()
        code, _, werr = _finish(winner)
        assert code == 0, werr
        start = next(read_events(path))
        assert isinstance(start, ev.SessionStart) and start.participant == f"P{ready[0]}"
        assert verify_file(path).ok
        _no_temporary_files(tmp_path)
        time.sleep(0.01)
