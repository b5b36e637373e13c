"""Faults at seeded random points of live sessions (shared by the fault tests and ``make soak``).

A trial runs one live session in a real subprocess, either ``dalog record --jsonl`` fed a
scripted robot (turns, corrections, undos, bad lines), a Python program driving
:class:`dalog.Session` (``python tests/faults.py api OUT SEED``), or ``dalog record`` on
a terminal (a pty) answered key by key by a scripted operator, and sends it SIGKILL,
SIGINT or SIGTERM after a seeded random delay once it is ready. Then it checks what a
researcher relies on:

* no answered turn lost: every decision the session printed (the robot acted on it) is
  in the file, the same event (on the terminal: the same turn, motion and speech);
* no traceback on stderr, and no hang (the process ends within :data:`TIMEOUT_S`);
* the file verifies (``dalog.replay.files.verify_file``); after SIGINT/SIGTERM it is finished
  (footer and a SessionEnd), after SIGKILL it is unfinished and ``recover`` makes a copy
  that verifies and replays (teacher-forced).
"""

from __future__ import annotations

import json
import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final

ROOT: Final = Path(__file__).resolve().parent.parent
DALOG: Final = [sys.executable, "-m", "dalog"]
ENV: Final = {**os.environ, "CI": "1", "COLUMNS": "200", "PYTHONWARNINGS": "ignore"}
TIMEOUT_S: Final = 30.0
FAULTS: Final = {"SIGKILL": signal.SIGKILL, "SIGINT": signal.SIGINT,
                 "SIGTERM": signal.SIGTERM}
MODES: Final = ("jsonl", "api", "terminal")
#: The longest wait before the fault on the terminal (seconds): its operator is slower
#: than a robot's pipe, and most of its time is spent at a prompt, waiting for a key.
TERMINAL_DELAY_S: Final = 1.0


@dataclass
class Outcome:
    """What one trial saw (``problems`` empty: it passed)."""

    mode: str
    fault: str
    seed: int
    decisions: int = 0
    lost: int = 0
    traceback: bool = False
    hang: bool = False
    finished: bool = False
    #: the session ended before the session's own end (the fault cut it)
    cut: bool = False
    problems: list[str] = field(default_factory=list)


def robot_lines(rng: random.Random, turns: int) -> list[str]:
    """A scripted robot: turns with corrections, undos and a few bad lines."""
    objects, texts = ("apple", "banana"), ("ringo da yo", "banana desu ka", "ringo da ne",
                                           "banana da yo", "oishi sou da ne")
    out: list[str] = []
    for _ in range(turns):
        out.append(json.dumps({"type": "perception", "object": rng.choice(objects)}))
        out.append(json.dumps({"type": "utterance", "text": rng.choice(texts)}))
        if rng.random() < 0.15:
            out.append(json.dumps({"type": "correction", "target": "utterance",
                                   "text": rng.choice(texts)}))
        if rng.random() < 0.1:
            out.append("\xff not json")
        out.append(json.dumps({"type": "reward", "value": rng.choice([1, -1])}))
        if rng.random() < 0.15:
            out.append(json.dumps({"type": "undo"}))
            out.append(json.dumps({"type": "reward", "value": rng.choice([1, -1])}))
    out.append(json.dumps({"type": "end"}))
    return out


def _start(mode: str, path: Path, seed: int) -> subprocess.Popen[bytes]:
    if mode == "jsonl":
        cmd = [*DALOG, "record", "--jsonl", "-o", str(path), "-p", "F", "--seed", str(seed)]
    else:
        cmd = [sys.executable, str(Path(__file__).resolve()), "api", str(path), str(seed)]
    # SIGINT back to its default in the child: a background parent (``make soak &``)
    # ignores it, and a child that inherits SIG_IGN would never see the fault
    return subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=ENV, cwd=ROOT,
                            preexec_fn=_default_sigint)


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def run_trial(mode: str, fault: str, seed: int, folder: Path) -> Outcome:
    """One session, one fault at a random point, every check."""
    rng = random.Random(f"{mode}/{fault}/{seed}")
    path = folder / f"{mode}-{fault}-{seed}.mcap"
    out = Outcome(mode=mode, fault=fault, seed=seed)
    if mode == "terminal":
        return _terminal_trial(out, rng, path, folder)
    proc = _start(mode, path, seed)
    assert proc.stdin is not None and proc.stdout is not None and proc.stderr is not None
    replies: list[dict[str, object]] = []
    ready = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            try:
                replies.append(json.loads(line))
            except ValueError:
                continue
            ready.set()
        ready.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    if not ready.wait(TIMEOUT_S):
        out.hang = True
    lines = robot_lines(rng, 400) if mode == "jsonl" else []

    def feed() -> None:
        assert proc.stdin is not None
        try:
            for line in lines:
                proc.stdin.write(line.encode("utf-8", "surrogateescape") + b"\n")
            proc.stdin.flush()
        except (BrokenPipeError, OSError):
            pass

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    time.sleep(rng.uniform(0.0, 0.25))
    if proc.poll() is None:
        proc.send_signal(FAULTS[fault])
    try:
        proc.wait(TIMEOUT_S)
    except subprocess.TimeoutExpired:
        out.hang = True
        proc.kill()
        proc.wait()
    reader.join(5)
    with __import__("contextlib").suppress(OSError):
        proc.stdin.close()
    stderr = proc.stderr.read().decode("utf-8", "replace")
    out.traceback = "Traceback" in stderr
    if out.traceback:
        out.problems.append(f"traceback: {stderr[-500:]}")
    if out.hang:
        out.problems.append("hang")
    _check_file(out, path, replies, folder)
    return out


def _check_file(out: Outcome, path: Path, replies: list[dict[str, object]],
                folder: Path) -> None:
    from dalog import events as ev
    from dalog.mcap import open_recording, recover
    from dalog.replay.files import replay_file, verify_file

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            rec = open_recording(path)
            events = [m.event for m in rec.messages()]
        except Exception as exc:
            out.problems.append(f"unreadable: {exc}")
            return
        by_seq = {e.seq: e for e in events}
        decisions = [r for r in replies if r.get("type") == "decision"]
        out.decisions = len(decisions)
        by_turn: dict[int, list[ev.Decision]] = {}
        for e in events:
            if isinstance(e, ev.Decision):
                by_turn.setdefault(e.turn, []).append(e)
        for d in decisions:
            # (the terminal prints no seq: then any decision of that turn)
            found = ([by_seq.get(d["seq"])] if "seq" in d  # type: ignore[call-overload]
                     else by_turn.get(d["turn"], []))  # type: ignore[call-overload]
            if not any(isinstance(e, ev.Decision) and e.turn == d["turn"]
                       and e.motion == d["motion"] and e.speech == d["speech"]
                       for e in found):
                out.lost += 1
        if out.lost:
            out.problems.append(f"{out.lost} printed decisions not in the file")
        closed = bool(events) and isinstance(events[-1], ev.SessionEnd)
        out.finished = rec.finished and closed
        last = events[-1] if events else None
        out.cut = not (isinstance(last, ev.SessionEnd) and last.reason == "completed")
        if len(events) < 1:
            if out.fault != "SIGKILL":
                out.problems.append("no session start")
            return
        try:
            v = verify_file(path)
        except Exception as exc:
            out.problems.append(f"verify raised: {exc}")
            return
        if not v.ok:
            out.problems.append(f"verify failed (finished={v.finished}): {v.mismatch}")
        if out.fault != "SIGKILL" and not out.finished:
            out.problems.append("a SIGINT/SIGTERM left an unfinished file")
        if not out.finished:
            fixed = folder / f"{path.stem}-recovered.mcap"
            try:
                recover(path, fixed, overwrite=True)
                if not verify_file(fixed).ok:
                    out.problems.append("the recovered copy fails verify")
                replay_file(fixed, folder / f"{path.stem}-replayed.mcap", overwrite=True)
            except Exception as exc:
                out.problems.append(f"recover/replay of the unfinished file: {exc}")


_MOTIONS: Final = {"NOD": "nod", "HEAD SHAKE": "shake", "no motion": "none"}
_TURN: Final = re.compile(r"── turn (\d+) ·")
_ROBOT: Final = re.compile(r'robot: (NOD|HEAD SHAKE|no motion)(?:, says "([^"]*)")?')


def _terminal_trial(out: Outcome, rng: random.Random, path: Path, folder: Path) -> Outcome:
    """``dalog record`` on a pty, an operator answering every prompt at once (objects,
    utterances and rewards drawn from ``rng``), the fault after up to
    :data:`TERMINAL_DELAY_S`; the decisions are the ``robot:`` lines it printed, each
    under its ``turn N`` header."""
    import pexpect

    child = pexpect.spawn(DALOG[0], [*DALOG[1:], "record", "-o", str(path), "-p", "T",
                                     "--seed", str(out.seed)],
                          env=ENV, cwd=str(ROOT), encoding="utf-8", timeout=TIMEOUT_S,
                          preexec_fn=_default_sigint)
    child.delaybeforesend = None
    texts = ("ringo da yo", "banana desu ka", "ringo da ne", "banana da yo")
    answers = [(rng.choice("ab"), rng.choice(texts), rng.choice("+-")) for _ in range(400)]
    shown: list[str] = []
    ready = threading.Event()

    def operate() -> None:
        prompts = [r"object shown\?[^>]*> ", r"utterance \([^)]*\) > ",
                   r"reward \[\+/-\][^>]*> ", pexpect.EOF]
        turn = 0
        try:
            while True:
                i = child.expect(prompts)
                shown.append(child.before + (child.after if isinstance(child.after, str)
                                             else ""))
                ready.set()
                key, text, reward = answers[turn % len(answers)]
                if i == 0:
                    turn += 1
                    child.send(key)
                elif i == 1:
                    child.sendline(text)
                elif i == 2:
                    child.send(reward)
                else:
                    return
        except (pexpect.TIMEOUT, OSError):
            return
        finally:
            ready.set()

    operator = threading.Thread(target=operate, daemon=True)
    operator.start()
    if not ready.wait(TIMEOUT_S):
        out.hang = True
    time.sleep(rng.uniform(0.0, TERMINAL_DELAY_S))
    if child.isalive():
        child.kill(FAULTS[out.fault])
    operator.join(TIMEOUT_S)
    if operator.is_alive() or child.isalive():
        out.hang = True
        child.kill(signal.SIGKILL)
        operator.join(5)
    child.close()
    text = "".join(shown)
    out.traceback = "Traceback" in text
    if out.traceback:
        out.problems.append(f"traceback: {text[-500:]}")
    if out.hang:
        out.problems.append("hang")
    want = {"SIGINT": 130, "SIGTERM": 143}.get(out.fault)
    if want is not None and child.exitstatus != want and not out.hang:
        out.problems.append(f"exit status {child.exitstatus} (signal {child.signalstatus}), "
                            f"not {want}")
    replies: list[dict[str, object]] = []
    turn = 0
    for m in re.finditer(f"{_TURN.pattern}|{_ROBOT.pattern}", text):
        if m.group(1) is not None:
            turn = int(m.group(1))
        else:
            replies.append({"type": "decision", "turn": turn,
                            "motion": _MOTIONS[m.group(2)], "speech": m.group(3) or "none"})
    _check_file(out, path, replies, folder)
    return out


def api_child(path: str, seed: int) -> None:
    """A Python program recording with :class:`dalog.Session`, printing each decision."""
    from dalog import Session

    rng = random.Random(seed)
    objects = ("apple", "banana")
    texts = ("ringo da yo", "banana desu ka", "ringo da ne", "banana da yo")
    try:
        with Session(path, participant="A", seed=seed) as s:
            print(json.dumps({"type": "ready"}), flush=True)
            for _ in range(400):
                s.perceive(rng.choice(objects))
                d = s.hear(rng.choice(texts))
                if rng.random() < 0.15:
                    d2 = s.correct(text=rng.choice(texts))
                    assert d2 is not None
                    d = d2
                print(json.dumps({"type": "decision", "turn": d.turn, "seq": d.seq,
                                  "motion": d.motion, "speech": d.speech}), flush=True)
                s.reward(rng.choice([1, -1]))
                if rng.random() < 0.15:
                    s.undo()
                    s.reward(rng.choice([1, -1]))
    except KeyboardInterrupt:
        sys.exit(130)


def summarise(outcomes: list[Outcome]) -> str:
    """The soak table: trials per fault and mode, turns lost, failing files, tracebacks."""
    rows = ["mode     fault    trials  cut  decisions  lost  finished-fail-verify  tracebacks  "
            "hangs  problems"]
    for mode in MODES:
        for fault in FAULTS:
            group = [o for o in outcomes if o.mode == mode and o.fault == fault]
            if not group:
                continue
            ffv = sum(1 for o in group if o.finished and any("verify" in p
                                                              for p in o.problems))
            rows.append(
                f"{mode:8} {fault:8} {len(group):6}  {sum(o.cut for o in group):3}  "
                f"{sum(o.decisions for o in group):9}  "
                f"{sum(o.lost for o in group):4}  {ffv:20}  "
                f"{sum(o.traceback for o in group):10}  {sum(o.hang for o in group):5}  "
                f"{sum(bool(o.problems) for o in group):8}")
    return "\n".join(rows)


def main(argv: list[str]) -> int:
    if argv and argv[0] == "api":
        api_child(argv[1], int(argv[2]))
        return 0
    import argparse
    import tempfile

    ap = argparse.ArgumentParser(description="make soak: faults at random points of live "
                                 "sessions")
    ap.add_argument("--trials", type=int, default=1002)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES),
                    help="the sessions to fault (default: all)")
    ap.add_argument("--faults", nargs="+", choices=list(FAULTS), default=list(FAULTS),
                    help="the signals to send (default: all)")
    args = ap.parse_args(argv)
    combos = [(m, f) for m in args.modes for f in args.faults]
    outcomes: list[Outcome] = []
    t0 = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.trials):
            mode, fault = combos[i % len(combos)]
            o = run_trial(mode, fault, args.seed + i, Path(tmp))
            outcomes.append(o)
            for p in o.problems:
                print(f"trial {i} ({mode} {fault} seed {args.seed + i}): {p}", flush=True)
            for f in Path(tmp).iterdir():
                f.unlink()
    print(summarise(outcomes))
    print(f"{len(outcomes)} trials in {time.time() - t0:.0f} s; "
          f"{sum(bool(o.problems) for o in outcomes)} with problems")
    return 1 if any(o.problems for o in outcomes) else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
