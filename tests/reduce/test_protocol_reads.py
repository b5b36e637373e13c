"""Meaning checked on every read: a recording that breaks the protocol (reward before
decision, unknown particle, two session starts, alpha=5, turn going backwards, undo out
of place, ...) is refused by every read command in one line naming file, turn and rule;
``--lenient`` turns it into one warning and the command reads on where it can."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import violations

from dalog.errors import ProtocolError
from dalog.mcap import ProtocolViolationWarning, open_recording, read_events
from dalog.reduce.check import RULES

import read_commands

#: the rule each violation breaks (its text is in the one line)
BROKEN = {
    "reward-before-decision": "derived", "unknown-particle": "names",
    "two-session-starts": "one-recording", "alpha-5": "parameters",
    "turn-backwards": "turn-order", "undo-out-of-place": "undo",
    "derived-before-start": "start", "event-after-end": "end",
    "utterance-without-decision": "derived",
}
#: commands that re-reduce: with --lenient they warn, then stop where the learner cannot
REDUCING = {"verify", "replay", "sweep"}
COMMANDS = tuple(read_commands.READ_COMMANDS)
#: DALOG_PROTOCOL_MATRIX=full: every violation x every command (90 + 30 runs, ~3 min);
#: else every command meets 3 violations (and each violation 3+ commands), lenient 1
FULL = os.environ.get("DALOG_PROTOCOL_MATRIX") == "full"
NAMES = sorted(violations.VIOLATIONS)


def _cases(command: str, k: int) -> list[str]:
    if FULL:
        return NAMES
    i = COMMANDS.index(command)
    return [NAMES[(k * i + j) % len(NAMES)] for j in range(k)]


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return violations.corpus(tmp_path_factory.mktemp("violations"))


def test_the_corpus_breaks_every_rule_it_names() -> None:
    assert set(BROKEN) == set(violations.VIOLATIONS)
    assert set(BROKEN.values()) <= set(RULES)


@pytest.mark.parametrize("name", sorted(violations.VIOLATIONS))
def test_a_violation_is_one_error_naming_file_turn_and_rule(
        corpus: dict[str, Path], name: str) -> None:
    with pytest.raises(ProtocolError) as info:
        list(read_events(corpus[name]))
    message = str(info.value)
    assert "\n" not in message and str(corpus[name]) in message
    assert "turn " in message and RULES[BROKEN[name]] in message, message


def test_the_valid_base_reads(corpus: dict[str, Path]) -> None:
    assert len(list(read_events(corpus["valid"]))) > 40


@pytest.mark.parametrize("name", sorted(violations.VIOLATIONS))
def test_a_lenient_reader_warns_once_and_reads_every_event(
        corpus: dict[str, Path], name: str) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        events = list(open_recording(corpus[name], lenient=True).events())
        n = sum(1 for _ in open_recording(corpus[name], lenient=True).messages_skipping(()))
    assert [type(w.message) for w in caught] == [ProtocolViolationWarning] * 2
    assert len(events) == n > 0


def _argv(command: str, path: Path, out: Path) -> list[str]:
    return read_commands.argv(command, path, out)


def _run(argv: list[str]) -> subprocess.CompletedProcess[str]:
    return read_commands.run(argv)


def _runs(command: str, names: list[str], corpus: dict[str, Path], tmp: Path,
          *extra: str) -> dict[str, subprocess.CompletedProcess[str]]:
    def one(name: str) -> subprocess.CompletedProcess[str]:
        out = tmp / name
        out.mkdir()
        return _run([*_argv(command, corpus[name], out), *extra])

    with ThreadPoolExecutor(3) as pool:
        return dict(zip(names, pool.map(one, names), strict=True))


@pytest.mark.parametrize("command", COMMANDS)
def test_every_read_command_refuses_every_violation_in_one_line(
        corpus: dict[str, Path], tmp_path: Path, command: str) -> None:
    """recover instead keeps the file up to the violation and says where it stopped
    (issue 23, C: its copy must read); a violation in the session start it refuses."""
    for name, proc in _runs(command, _cases(command, 3), corpus, tmp_path).items():
        lines = proc.stderr.strip().splitlines()
        if command == "recover" and proc.returncode == 0:
            assert "stopped there, the rest dropped" in proc.stdout, (name, proc.stdout)
            assert RULES[BROKEN[name]] in proc.stdout and proc.stderr == "", name
            assert read_events(tmp_path / name / "rec.mcap")  # its copy reads
            continue
        assert proc.returncode != 0, (name, proc.stdout)
        assert "Traceback" not in proc.stderr and len(lines) == 1, (name, proc.stderr)
        assert lines[0].startswith("dalog: error: ") and str(corpus[name]) in lines[0]
        assert RULES[BROKEN[name]] in lines[0], (name, lines[0])


LENIENT_CASES = ["unknown-particle", "turn-backwards", "two-session-starts"]


@pytest.mark.parametrize("command", COMMANDS)
def test_lenient_warns_once_and_reads_on(
        corpus: dict[str, Path], tmp_path: Path, command: str) -> None:
    cases = LENIENT_CASES if FULL else [LENIENT_CASES[COMMANDS.index(command) % 3]]
    for name, proc in _runs(command, cases, corpus, tmp_path, "--lenient").items():
        lines = proc.stderr.strip().splitlines()
        assert "Traceback" not in proc.stderr, (name, proc.stderr)
        warned = [line for line in lines if line.startswith("dalog: warning: ")]
        assert warned and RULES[BROKEN[name]] in warned[0], (name, proc.stderr)
        assert all(line.startswith("dalog: ") for line in lines), (name, proc.stderr)
        if command in REDUCING:  # a learner cannot fold it: one error line after the warning
            assert proc.returncode != 0 and lines[-1].startswith("dalog: error: "), name
        else:
            assert proc.returncode == 0 and len(warned) == 1, (name, proc.stderr)


@pytest.mark.parametrize("jobs", [1, 2])
def test_dalog_load_refuses_a_violation_and_lenient_reads_it(
        corpus: dict[str, Path], jobs: int) -> None:
    """dalog.load (the Python API) is a read command too; run in a fresh interpreter so
    that its worker processes start with the caller's choice."""
    code = f"""
import warnings, dalog
from dalog.errors import ProtocolError
bad, good = {str(corpus["unknown-particle"])!r}, {str(corpus["valid"])!r}
try:
    dalog.load([bad, good], jobs={jobs})
except ProtocolError as exc:
    print("refused:", exc)
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    data = dalog.load([bad, good], jobs={jobs}, lenient=True)
print("warnings:", len(caught), caught[0].message if caught else "")
print("sessions:", data.sessions.collect().height)
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, env={k: v for k, v in os.environ.items()
                                            if k != "DALOG_LENIENT"})
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("refused: ") and RULES["names"] in lines[0], proc.stdout
    assert lines[1].startswith("warnings: 1 ") and "unknown particle" in lines[1], proc.stdout
    assert lines[2] == "sessions: 2", proc.stdout


def test_a_gap_is_a_violation_of_the_rule_whole() -> None:
    """Damaged bytes a reader skipped (StreamCheck.gap) are refused like any broken rule
    (issue 23, B: some readers took what was left after the damage): one line naming the
    bytes and the rule; before the gap the stream checked as usual."""
    import msgspec

    from dalog import events as ev
    from dalog.reduce.check import StreamCheck

    events = [msgspec.structs.replace(e, seq=k) for k, e in enumerate(violations.base())]
    check = StreamCheck("x.mcap")
    for e in events[:10]:
        check.event(e)
    with pytest.raises(ProtocolError, match=re.escape(RULES["whole"])) as info:
        check.gap(100, 250)
    assert "damaged bytes 100-250 (150 bytes)" in str(info.value)
    assert "\n" not in str(info.value)
    assert isinstance(events[0], ev.SessionStart)


def test_a_stream_without_a_session_start_is_no_recording() -> None:
    """issue 23, J: a file with no dalog message at all is refused by every reader."""
    from dalog.errors import FileFormatError
    from dalog.reduce.check import StreamCheck

    with pytest.raises(FileFormatError, match="no session start"):
        StreamCheck("x.mcap").finish()

