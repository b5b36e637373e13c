"""Every example a user is shown runs as written, on the recordings.

Protects (issue 14.6): each example of every command's ``--help`` (the ``[bold]dalog
...[/bold]`` spans of its help text), every ``dalog`` line of the README's shell blocks,
the README's line-protocol transcript (replayed: dalog prints exactly its replies) and the
README's Python API block. Each runs as a real subprocess in a fresh folder holding a copy
of ``recordings/`` and nothing else but what an earlier example of the same source wrote
(the record example makes ``S13.mcap``, replay makes ``S13-a02.mcap``, ...), plus
``crashed.mcap``: a live session killed with SIGKILL mid-way, for the recover examples.

How an example is fed: ``dalog record`` at the terminal gets a few scripted key presses
(:data:`TERMINAL_KEYS`), ``dalog record --jsonl`` a few protocol turns
(:data:`JSONL_TURNS`); in a pipeline (``robot-bridge | dalog record --jsonl ... |
robot-actuators``) only the ``dalog`` part runs, with that input. Only ``dalog`` lines
of ``sh`` blocks run: ``make`` lines are the Makefile's targets, which CI runs on their own
(``make test``) or which have their own tests (``tests/test_analysis_scripts.py``); what
runs elsewhere (a real Dask cluster's scheduler and workers) is shown in ``text`` blocks.
An example passes when it exits 0 with no ``dalog: error`` and no traceback on stderr.
Python blocks are executed in such a folder too (``robot`` given as a stand-in).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path
from types import SimpleNamespace

import pytest
import typer.main

from dalog.cli import app
from dalog.commands import VERBS

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
BIN = Path(sys.executable).parent
ENV = {**os.environ, "CI": "1", "COLUMNS": "200", "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}"}

#: Key presses for the terminal recorder: two turns (the second one's reward undone and
#: given again), then quit.
TERMINAL_KEYS = "a\nringo da yo\n+\nb\nbanana desu ka\n-\nu\n+\nq\n"

#: Two turns of the line protocol, then ``end``.
JSONL_TURNS = "".join(json.dumps(line) + "\n" for line in [
    {"type": "perception", "object": "apple"},
    {"type": "utterance", "text": "ringo da yo"},
    {"type": "reward", "value": 1},
    {"type": "perception", "object": "banana"},
    {"type": "utterance", "text": "banana desu ka"},
    {"type": "reward", "value": -1},
    {"type": "end"},
])

EXAMPLE = re.compile(r"\[bold\](dalog\s.*?)\[/bold\]", re.S)
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)


def help_examples() -> list[tuple[str, str]]:
    """(verb, example) for every example of every command's help text, in VERBS order."""
    group = typer.main.get_command(app)
    commands = group.commands  # type: ignore[attr-defined]
    out = []
    for verb in VERBS:
        text = commands[verb].help or ""
        out += [(verb, " ".join(m.group(1).split())) for m in EXAMPLE.finditer(text)]
    return out


def readme_blocks(language: str) -> list[str]:
    return [m.group(2) for m in FENCE.finditer(README.read_text(encoding="utf-8"))
            if m.group(1) == language]


def readme_shell_lines() -> list[str]:
    """Every command line of the README's ``sh`` blocks, comments removed."""
    lines = []
    for block in readme_blocks("sh"):
        for line in block.splitlines():
            line = re.sub(r"\s+#\s.*$", "", line).strip()
            if line and not line.startswith("#"):
                lines.append(line)
    return lines


def _sandbox(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copytree(ROOT / "recordings", folder / "recordings",
                    ignore=shutil.ignore_patterns("*.py", "*.md"))
    _crashed(folder / "crashed.mcap")
    return folder


def _crashed(path: Path) -> None:
    """A live recording of a few turns whose process was killed with SIGKILL."""
    proc = subprocess.Popen([sys.executable, "-m", "dalog", "record", "--jsonl", "-o",
                             str(path), "-p", "K1", "--seed", "3"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=ENV)
    assert proc.stdin is not None and proc.stdout is not None
    assert json.loads(proc.stdout.readline())["type"] == "ready"
    for _ in range(3):
        proc.stdin.write(b'{"type":"perception","object":"apple"}\n'
                         b'{"type":"utterance","text":"ringo desu ka"}\n')
        proc.stdin.flush()
        assert json.loads(proc.stdout.readline())["type"] == "decision"
        proc.stdin.write(b'{"type":"reward","value":1}\n')
        proc.stdin.flush()
    time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)


def _feed(command: str) -> tuple[str, str]:
    """The command to run (the ``dalog`` part of a pipeline) and what it reads."""
    if "|" in command:
        command = next(part.strip() for part in command.split("|")
                       if part.strip().startswith("dalog "))
    if command.startswith("dalog record"):
        return command, JSONL_TURNS if "--jsonl" in command else TERMINAL_KEYS
    return command, ""


def _study_failure(command: str, cwd: Path) -> str:
    """``dalog study`` as written (on a free port: ``--port 0`` added), driven by a
    scripted console over its WebSocket: one turn, then End."""
    from websockets.sync.client import connect

    proc = subprocess.Popen(["bash", "-c", command + " --port 0"], cwd=cwd, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV)
    assert proc.stdout is not None
    try:
        url = ""
        for line in proc.stdout:
            if line.strip().startswith("console"):
                url = line.split()[-1]
                break
        if not url:
            return f"{command}: printed no console address\n{proc.communicate()[1]}"
        with urllib.request.urlopen(url.removesuffix("console") + "session.json") as r:
            sid = json.load(r)["sid"]
        with connect(url.replace("http", "ws", 1).removesuffix("console") + "ws") as ws:
            ws.send(json.dumps({"type": "hello", "sid": sid, "client": "c", "role": "console"}))
            for seq, msg in enumerate([{"type": "perception", "object": "apple"},
                                       {"type": "utterance", "text": "ringo da yo"},
                                       {"type": "reward", "value": 1}, {"type": "end"}], 1):
                ws.send(json.dumps({"sid": sid, "client": "c", "seq": seq, **msg}))
                while json.loads(ws.recv(timeout=30)).get("type") != "ack":
                    pass
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    if "Traceback" in err or "dalog: error" in err or proc.returncode or "1 turns" not in out:
        return f"{command}: exit {proc.returncode}\n{out[-1000:]}\n{err[-2000:]}"
    return ""


def _failure(command: str, cwd: Path) -> str:
    """Why ``command`` failed in ``cwd`` ('' when it ran cleanly)."""
    if command.startswith("dalog study"):
        return _study_failure(command, cwd)
    command, stdin = _feed(command)
    proc = subprocess.run(["bash", "-c", command], cwd=cwd, input=stdin, text=True,
                          capture_output=True, env=ENV, timeout=300)
    if "Traceback" in proc.stderr or "dalog: error" in proc.stderr or proc.returncode:
        return f"{command}: exit {proc.returncode}\n{proc.stderr[-2000:]}"
    return ""


def _run(command: str, cwd: Path) -> None:
    failure = _failure(command, cwd)
    assert not failure, f"example failed: {failure}"


def _run_all(commands: list[str], cwd: Path) -> None:
    """Run every command; one that needs what a later one writes (the table example
    reading the dataset the export example makes) runs again after it: passes repeat
    while they make progress, and whatever still fails is the test's failure."""
    pending = list(commands)
    while pending:
        failures = {command: _failure(command, cwd) for command in pending}
        still = [command for command in pending if failures[command]]
        assert len(still) < len(pending), "examples failed:\n" + "\n".join(
            failures[command] for command in still)
        pending = still


def test_every_command_shows_at_least_one_runnable_example() -> None:
    verbs = {verb for verb, _ in help_examples()}
    assert verbs == set(VERBS), f"no [bold]dalog ...[/bold] example: {set(VERBS) - verbs}"


def test_every_help_example_runs_as_written(tmp_path: Path) -> None:
    _run_all([example for _verb, example in help_examples()], _sandbox(tmp_path / "help"))


def test_every_readme_command_runs_as_written(tmp_path: Path) -> None:
    folder = _sandbox(tmp_path / "readme")
    lines = readme_shell_lines()
    assert len(lines) >= 20  # the parser found the tour, not nothing
    ran = 0
    for line in lines:
        if line.startswith("dalog ") or "| dalog " in line:
            _run(line, folder)
            ran += 1
    assert ran >= 20


def _is_input(line: str) -> bool:
    # The transcript's convention: the robot writes JSON as Python's json.dumps does
    # ('": "'), dalog replies compactly ('":"')
    return line.startswith('{"type": ')


def test_readme_line_protocol_transcript_is_what_dalog_prints(tmp_path: Path) -> None:
    (block,) = [b for b in readme_blocks("text") if b.startswith("$ dalog record --jsonl")]
    first, *rest = block.splitlines()
    lines = [re.sub(r"\s+(->|<-) std(in|out)$", "", line).strip() for line in rest]
    inputs = [line for line in lines if _is_input(line)]
    expected = [json.loads(line) for line in lines if line and not _is_input(line)]
    assert len(inputs) >= 5 and len(expected) >= 5
    proc = subprocess.run(["bash", "-c", first.removeprefix("$ ")], cwd=tmp_path,
                          input="\n".join(inputs) + "\n", text=True, capture_output=True,
                          env=ENV, timeout=120)
    assert proc.returncode == 0, proc.stderr
    got = [json.loads(line) for line in proc.stdout.splitlines()]
    assert got == expected


def test_every_readme_python_block_runs(tmp_path: Path,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    blocks = readme_blocks("python")
    assert any("dalog.Session" in b for b in blocks) and any("dalog.load" in b for b in blocks)
    monkeypatch.chdir(_sandbox(tmp_path / "python"))
    acted: list[tuple[str, str]] = []
    robot = SimpleNamespace(act=lambda motion, speech: acted.append((motion, speech)))
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {"robot": robot})
    assert len(acted) == 1  # the API block's one decision reached the robot
    from dalog.mcap import read_events
    from dalog.replay.files import verify_file

    assert any(type(e).__name__ == "Undo" for e in read_events("S13.mcap"))
    assert verify_file("S13.mcap").ok
