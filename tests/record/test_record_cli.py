"""`dalog record` end to end: the robot line protocol and the operator's terminal."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pexpect
import pytest

from dalog import events as ev
from dalog.mcap import open_recording, read_events, recover

DALOG = [sys.executable, "-m", "dalog"]
ENV = {**os.environ, "CI": "1", "COLUMNS": "200"}


def _record_on_pty(f: Path, participant: str, *args: str) -> pexpect.spawn:
    """``dalog record -o F -p PARTICIPANT ARGS`` on a pseudo-terminal, as an operator runs
    it."""
    return pexpect.spawn(DALOG[0], [*DALOG[1:], "record", "-o", str(f), "-p", participant,
                                    *args], env=ENV, encoding="utf-8", timeout=30)


def _lines(*objs: object) -> str:
    return "".join((o if isinstance(o, str) else json.dumps(o)) + "\n" for o in objs)


def test_line_protocol_end_to_end_with_malformed_lines(tmp_path: Path) -> None:
    f = tmp_path / "robot.mcap"
    stdin = _lines(
        {"type": "reward", "value": 1},                      # 1: reward before any decision
        {"type": "perception", "object": "apple", "confidence": 0.9},
        "this is not json",                                  # 3
        {"type": "utterance", "text": "ringo da yo"},        # 4 -> decision
        {"type": "reward", "value": "+"},
        {"type": "perception", "object": "cherry"},          # 6: unknown object
        {"type": "perception", "object": "banana"},
        {"type": "utterance", "text": "ringo desu"},         # 8: no particle
        {"type": "utterance", "text": "ringo desu ka"},      # 9 -> decision
        {"type": "correction", "target": "utterance", "text": "banana desu ka"},  # -> decision
        {"type": "reward", "value": 7},                      # 11: bad value
        {"type": "reward", "value": -1},
        {"type": "launch", "rocket": True},                  # 13: unknown type
        {"type": "end"},
    )
    proc = subprocess.run([*DALOG, "record", "--jsonl", "-o", str(f), "-p", "R1", "--seed", "5"],
                          input=stdin, capture_output=True, text=True, env=ENV, timeout=60)
    assert proc.returncode == 0, proc.stderr
    out = [json.loads(line) for line in proc.stdout.splitlines()]
    assert out[0] == {"type": "ready", "file": str(f), "participant": "R1",
                      "learner": "stepwise", "seed": 5}
    errors = {o["line"]: o["message"] for o in out if o["type"] == "error"}
    assert set(errors) == {1, 3, 6, 8, 11, 13}
    assert "decision" in errors[1] and "cherry" in errors[6] and "particle" in errors[8]
    decisions = [o for o in out if o["type"] == "decision"]
    assert [(d["turn"], d["attempt"]) for d in decisions] == [(1, 0), (2, 0), (2, 1)]
    assert all(d["motion"] in ("nod", "shake", "none") for d in decisions)
    assert out[-1] == {"type": "end", "turns": 2, "reason": "completed", "file": str(f)}
    events = list(read_events(f))
    assert sum(isinstance(e, ev.Reward) for e in events) == 2
    assert sum(isinstance(e, ev.Perception) for e in events) == 2
    assert open_recording(f).finished


@pytest.mark.filterwarnings("ignore::dalog.mcap.UnfinishedRecordingWarning")
def test_line_protocol_survives_sigkill_after_k_answered_turns(tmp_path: Path) -> None:
    f = tmp_path / "killed.mcap"
    proc = subprocess.Popen([*DALOG, "record", "--jsonl", "-o", str(f), "-p", "R2"],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=ENV)
    assert proc.stdin is not None and proc.stdout is not None
    assert json.loads(proc.stdout.readline())["type"] == "ready"
    k = 4
    for turn in range(1, k + 1):
        proc.stdin.write(_lines({"type": "perception", "object": "banana"},
                                {"type": "utterance", "text": "banana da ne"}))
        proc.stdin.flush()
        decision = json.loads(proc.stdout.readline())
        assert decision["turn"] == turn
        proc.stdin.write(_lines({"type": "reward", "value": 1}))
        proc.stdin.flush()
    # a half turn, then the robot's process is killed
    proc.stdin.write(_lines({"type": "perception", "object": "apple"},
                            {"type": "utterance", "text": "ringo da yo"}))
    proc.stdin.flush()
    json.loads(proc.stdout.readline())
    time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    rec = open_recording(f)
    events = [m.event for m in rec.messages()]
    rewards = [e for e in events if isinstance(e, ev.Reward)]
    assert [r.judged_turn for r in rewards] == list(range(1, k + 1))
    assert not rec.finished
    fixed = tmp_path / "fixed.mcap"
    recover(f, fixed)
    assert open_recording(fixed).finished
    assert len(list(read_events(fixed))) == len(events)


def test_record_refuses_to_overwrite_and_says_so_in_one_line(tmp_path: Path) -> None:
    f = tmp_path / "taken.mcap"
    f.write_bytes(b"keep me")
    proc = subprocess.run([*DALOG, "record", "--jsonl", "-o", str(f), "-p", "X"], input="",
                          capture_output=True, text=True, env=ENV, timeout=60)
    assert proc.returncode != 0
    assert len(proc.stderr.strip().splitlines()) == 1 and "exists" in proc.stderr
    assert f.read_bytes() == b"keep me"


def test_record_rejects_an_unknown_parameter_listing_the_valid_ones(tmp_path: Path) -> None:
    f = tmp_path / "p.mcap"
    proc = subprocess.run([*DALOG, "record", "--jsonl", "-o", str(f), "-p", "X",
                           "--set", "alpah=0.2"], input="", capture_output=True, text=True,
                          env=ENV, timeout=60)
    assert proc.returncode != 0 and "alpah" in proc.stderr and "alpha" in proc.stderr
    assert "Traceback" not in proc.stderr and not f.exists()


def test_interactive_session_through_a_pseudo_terminal(tmp_path: Path) -> None:
    f = tmp_path / "op.mcap"
    child = _record_on_pty(f, "S13", "--seed", "11")
    try:
        # turn 1: a bad key, then apple; a bad word, then a good utterance; reward +
        child.expect("object shown")
        child.send("x")
        child.expect("not an object key")
        child.send("a")
        child.expect("utterance")
        child.sendline("sakura da yo")
        child.expect("unknown content word")
        child.expect("utterance")
        child.sendline("ringo da yo")
        child.expect("robot: ")
        child.expect(r"reward \[\+/-\]")
        child.send("?")
        child.expect("not a reward")
        child.send("+")
        # turn 2: a misheard utterance corrected before the reward
        child.expect("turn 2")
        child.expect("object shown")
        child.send("b")
        child.expect("utterance")
        child.sendline("りんごですか")
        child.expect(r"reward \[\+/-\]")
        child.send("c")
        child.expect("correct")
        child.send("u")
        child.expect("utterance actually said")
        child.sendline("banana desu ka")
        child.expect("after the correction")
        child.expect(r"reward \[\+/-\]")
        child.send("-")
        # turn 3: quit at the object prompt
        child.expect("turn 3")
        child.expect("object shown")
        child.send("q")
        child.expect(pexpect.EOF)
    finally:
        child.close()
    assert child.exitstatus == 0
    events = list(read_events(f))
    rewards = [e for e in events if isinstance(e, ev.Reward)]
    assert [r.value for r in rewards] == [1, -1]
    corrections = [e for e in events if isinstance(e, ev.Correction)]
    assert len(corrections) == 1 and corrections[0].word == "banana"
    assert corrections[0].label == "yes"
    utterances = [e for e in events if isinstance(e, ev.Utterance)]
    assert [u.text for u in utterances] == ["ringo da yo", "りんごですか"]
    end = events[-1]
    assert isinstance(end, ev.SessionEnd) and end.reason == "operator_quit" and end.turns == 2


def test_keys_typed_ahead_of_their_prompt_are_read_not_discarded(tmp_path: Path) -> None:
    """An operator who presses a key before its prompt is shown (the robot still
    answering, dalog still starting) has it count at that prompt: switching the terminal
    to one-key mode must not flush what was typed (tty.setcbreak's default TCSAFLUSH
    did: the session then waited for a key that had been pressed)."""
    f = tmp_path / "ahead.mcap"
    child = _record_on_pty(f, "S2")
    child.delaybeforesend = None
    try:
        child.send("b")  # before dalog has even started: typed ahead of the first prompt
        child.expect("utterance")
        child.sendline("banana desu ka")
        child.expect(r"reward \[\+/-\]")
        child.send("+")
        child.expect("object shown")
        child.send("q")
        child.expect(pexpect.EOF)
    finally:
        child.close()
    assert child.exitstatus == 0
    events = list(read_events(f))
    assert [e.object for e in events if isinstance(e, ev.Perception)] == ["banana"]
    assert [r.value for r in events if isinstance(r, ev.Reward)] == [1]


@pytest.mark.parametrize("sig, reason", [(signal.SIGINT, "interrupted"),
                                         (signal.SIGTERM, "interrupted")])
def test_ctrl_c_in_the_terminal_ends_the_session_cleanly(
        tmp_path: Path, sig: signal.Signals, reason: str) -> None:
    f = tmp_path / "c.mcap"
    child = _record_on_pty(f, "S2")
    child.expect("object shown")
    child.send("a")
    child.expect("utterance")
    child.sendline("ringo da yo")
    child.expect(r"reward \[\+/-\]")
    child.send("+")
    child.expect("object shown")
    if sig == signal.SIGINT:
        child.sendintr()
    else:
        child.kill(sig)
    child.expect(pexpect.EOF)
    output = child.before
    child.close()
    assert child.exitstatus == 128 + sig, output  # (130 or 143)
    assert "Traceback" not in output
    assert ("dalog: terminated" if sig == signal.SIGTERM else "dalog: interrupted") in output
    rec = open_recording(f)
    events = [m.event for m in rec.messages()]
    assert rec.finished
    end = events[-1]
    assert isinstance(end, ev.SessionEnd) and end.reason == reason and end.turns == 1


def test_record_serve_streams_a_live_view_and_still_records(tmp_path: Path) -> None:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    f = tmp_path / "served.mcap"
    stdin = _lines({"type": "perception", "object": "apple"},
                   {"type": "utterance", "text": "ringo da yo"},
                   {"type": "reward", "value": 1}, {"type": "end"})
    proc = subprocess.Popen([*DALOG, "record", "--jsonl", "--serve", "--serve-port", str(port),
                             "-o", str(f), "-p", "L1"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    assert proc.stdout is not None and proc.stdin is not None
    assert json.loads(proc.stdout.readline())["type"] == "ready"
    from test_foxglove import listening_addresses

    assert listening_addresses(port) in (["127.0.0.1"], None)  # local by default
    out, err = proc.communicate(stdin, timeout=60)
    proc.stderr = None  # type: ignore[assignment]
    proc = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
    assert proc.returncode == 0, proc.stderr
    assert f"127.0.0.1:{port}" in proc.stderr and "rerun" in proc.stderr
    assert sum(isinstance(e, ev.Reward) for e in read_events(f)) == 1


def test_the_terminal_echoes_the_parse_and_undoes_a_miskeyed_reward(tmp_path: Path) -> None:
    f = tmp_path / "undo.mcap"
    child = _record_on_pty(f, "S7", "--seed", "3")
    try:
        child.expect(r"object shown\? .*\(q quits\)")  # nothing to undo yet: no u offered
        child.send("a")
        child.expect("utterance")
        child.sendline("banana desu ka")
        # the parse comes before the robot's answer
        child.expect("heard: word 'banana', particle 'ka' · a No-utterance for the apple")
        child.expect("robot: ")
        child.expect(r"reward \[\+/-\]")
        child.send("+")                                   # mis-keyed
        child.expect("turn 2")
        child.expect(r"object shown\? .*u undoes the last reward")
        child.send("u")
        child.expect("undone: the reward of turn 1")
        child.expect(r"reward \[\+/-\]")
        child.send("-")                                   # the meant reward
        child.expect("turn 2")
        child.expect("object shown")
        child.send("b")
        child.expect("utterance")
        child.sendline("りんごですか")
        child.expect("heard: word 'apple', particle 'ka' · a No-utterance for the banana")
        child.expect(r"reward \[\+/-\]")
        child.send("+")
        child.expect("turn 3")
        child.expect("object shown")
        child.send("q")
        child.expect(pexpect.EOF)
    finally:
        child.close()
    assert child.exitstatus == 0
    events = list(read_events(f))
    assert [e.value for e in events if isinstance(e, ev.Reward)] == [1, -1, 1]
    undos = [e for e in events if isinstance(e, ev.Undo)]
    assert len(undos) == 1 and undos[0].turn == 1 and undos[0].reason == "operator"
    from dalog.replay.files import verify_file
    from dalog.world.protocol import kept_rewards

    assert [r.value for r in kept_rewards(events)] == [-1, 1]
    end = events[-1]
    assert isinstance(end, ev.SessionEnd) and end.turns == 2
    assert verify_file(f).ok
