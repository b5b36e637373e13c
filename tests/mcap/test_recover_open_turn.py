"""A cut live recording: its open turn and its torn last group, as every command sees them.

Protects (issue 12.1): a ``dalog record`` killed (SIGKILL) mid-turn leaves a file that
``verify``, ``replay`` and ``sweep`` accept and report as unfinished, and ``recover`` says
which turn the cut left open and that it kept it (no reward invented, the decision the
robot acted on not dropped) and that the session has no end; a torn last group (the cut
landed inside its write) is dropped and counted, and the turn it belonged to is reported
open. A closed session's recovery reports no open turn. Before the change ``recover``
said only "N messages kept".
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from dalog import events as ev
from dalog.record.open_turn import open_turn

DALOG = [sys.executable, "-m", "dalog"]
ENV = {**os.environ, "CI": "1", "COLUMNS": "300"}
TURN = (b'{"type":"perception","object":"apple"}\n'
        b'{"type":"utterance","text":"ringo da yo"}\n')


def _dalog(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*DALOG, *args], capture_output=True, text=True, env=ENV,
                          timeout=120)


def _killed_mid_turn(path: Path, turns: int) -> dict[str, object]:
    """``turns`` turns, the last decided and never rewarded, then SIGKILL; the last
    decision the robot received."""
    proc = subprocess.Popen([*DALOG, "record", "--jsonl", "-o", str(path), "-p", "K",
                             "--seed", "1"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, env=ENV)
    assert proc.stdin is not None and proc.stdout is not None
    assert json.loads(proc.stdout.readline())["type"] == "ready"
    decision: dict[str, object] = {}
    for i in range(turns):
        proc.stdin.write(TURN)
        proc.stdin.flush()
        decision = json.loads(proc.stdout.readline())
        assert decision["type"] == "decision"
        if i < turns - 1:
            proc.stdin.write(b'{"type":"reward","value":1}\n')
            proc.stdin.flush()
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    return decision


@pytest.fixture
def cut(tmp_path: Path) -> tuple[Path, dict[str, object]]:
    path = tmp_path / "cut.mcap"
    return path, _killed_mid_turn(path, 3)


def test_recover_says_which_turn_was_open_and_keeps_it(
        tmp_path: Path, cut: tuple[Path, dict[str, object]]) -> None:
    path, decision = cut
    out = tmp_path / "fixed.mcap"
    proc = _dalog("recover", str(path), "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    line = proc.stdout.strip()
    assert "\n" not in line and "Traceback" not in proc.stderr
    assert (f"turn 3 was open (cut after a decision ({decision['motion']}, "
            f"{decision['speech']}), before its reward): kept as it is") in line
    assert "the session has no end (cut after 2 judged turns)" in line
    assert _dalog("verify", str(out)).returncode == 0
    last = [e for e in _events(out) if isinstance(e, ev.Decision)][-1]
    assert (last.turn, last.motion, last.speech) == (3, decision["motion"], decision["speech"])


def _middle_of_last_chunk(data: bytes) -> int:
    """The offset halfway into the last Chunk record (opcode 0x06) of an MCAP file."""
    pos, last = 8, -1  # (after the magic)
    while pos + 9 <= len(data):
        length = int.from_bytes(data[pos + 1:pos + 9], "little")
        if data[pos] == 0x06:
            last = pos + (9 + length) // 2
        pos += 9 + length
    assert last > 0
    return last


def _events(path: Path) -> list[ev.Event]:
    import warnings

    from dalog.mcap import read_events

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return list(read_events(path))


@pytest.mark.parametrize("torn", [False, True], ids=["whole", "torn-last-group"])
def test_verify_replay_and_sweep_accept_a_cut_file_and_say_it_is_unfinished(
        tmp_path: Path, cut: tuple[Path, dict[str, object]], torn: bool) -> None:
    path, _ = cut
    if torn:  # the cut landed inside the write of the last group (turn 3's utterance and
        data = path.read_bytes()  # its decision: the file's last chunk)
        path.write_bytes(data[:_middle_of_last_chunk(data)])
    proc = _dalog("verify", str(path))
    assert proc.returncode == 0 and "unfinished" in proc.stdout, proc.stdout + proc.stderr
    assert proc.stderr.count("\n") == 1 and "unfinished recording" in proc.stderr
    replayed = _dalog("replay", str(path), "-o", str(tmp_path / "r.mcap"))
    assert replayed.returncode == 0 and "Traceback" not in replayed.stderr, replayed.stderr
    swept = _dalog("sweep", str(path), "--grid", "alpha=0.1,0.2", "-o",
                   str(tmp_path / "s.parquet"))
    assert swept.returncode == 0 and "unfinished recording" in swept.stderr, swept.stderr
    assert "Traceback" not in swept.stderr
    recovered = _dalog("recover", str(path), "-o", str(tmp_path / "f.mcap"))
    assert recovered.returncode == 0, recovered.stderr
    if torn:
        # some trailing bytes dropped (not "0"; "240 trailing bytes" holds "0 trailing")
        assert re.search(r"\b[1-9][0-9]* trailing bytes", recovered.stdout), recovered.stdout
        # the utterance's group was torn: the turn stopped after its perception
        assert "turn 3 was open (cut after a perception, before its reward)" in recovered.stdout
    else:
        assert "turn 3 was open (cut after a decision" in recovered.stdout
    assert _dalog("verify", str(tmp_path / "f.mcap")).returncode == 0


def test_recovering_a_closed_session_reports_no_open_turn(tmp_path: Path) -> None:
    path = tmp_path / "closed.mcap"
    proc = subprocess.run([*DALOG, "record", "--jsonl", "-o", str(path), "-p", "C"],
                          input=TURN + b'{"type":"reward","value":1}\n{"type":"end"}\n',
                          capture_output=True, env=ENV, timeout=60)
    assert proc.returncode == 0, proc.stderr
    recovered = _dalog("recover", str(path), "-o", str(tmp_path / "copy.mcap"))
    assert recovered.returncode == 0
    said = recovered.stdout.replace(str(tmp_path), "DIR")  # (a path may hold "open")
    assert "was open" not in said and "no end" not in said
    assert said.startswith("DIR/copy.mcap: 9 messages kept")


def test_open_turn_follows_undo_and_a_turn_only_begun(tmp_path: Path) -> None:
    """An undone reward reopens its turn; a perception alone is an open turn; a judged
    last turn is none (the fold behind recover's report)."""
    from dalog import Session

    f = tmp_path / "u.mcap"
    with Session(f, participant="U", seed=1) as s:
        s.perceive("apple")
        s.hear("ringo da yo")
        s.reward(1)
        assert open_turn(_events(f)).open is None
        s.undo()
        undone = open_turn(_events(f)).open
        assert undone is not None and undone.turn == 1 and "undone" in undone.reached
        s.reward(-1)
        s.perceive("banana")
        begun = open_turn(_events(f))
        assert begun.open is not None and begun.open.reached == "a perception"
        assert begun.judged == 1 and not begun.closed
