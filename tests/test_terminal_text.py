"""Text from recordings is escaped before a terminal: a participant id with rich markup
(``S1[/bold]``) and ANSI escape / control codes in ids, utterances and metadata neither
crash ``info``/``table`` nor reach the terminal raw (real ``dalog`` subprocesses)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import msgspec
import pytest
import violations
from hypothesis import given
from hypothesis import strategies as st

from dalog import events as ev
from dalog.terminal import CONTROL, terminal_text

PARTICIPANT = "S1[/bold]\x1b[31mRED\x07"
RAW = ("\x1b", "\x07", "\x08", "\x9b", "\u202e")


def _hostile(path: Path, *, particle: str | None = None) -> Path:
    events = violations.base()
    start = events[0]
    assert isinstance(start, ev.SessionStart)
    events[0] = msgspec.structs.replace(start, participant=PARTICIPANT, metadata={
        **start.metadata, "note[/]": "x\x1b]0;title\x07[red]y\u202e", "teacher": "\x1b[2J\x9b"})
    for i, e in enumerate(events):
        if isinstance(e, ev.Utterance):
            events[i] = msgspec.structs.replace(e, text="ringo\x1b[1m da [/bold] ka\x08")
            if particle is not None and e.turn == 2:
                events[i] = msgspec.structs.replace(events[i], particle=particle)
    return violations.write(path, events)


def _dalog(*argv: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "COLUMNS": "200"}
    return subprocess.run([sys.executable, "-m", "dalog", *argv], capture_output=True,
                          text=True, timeout=300, env=env)


def _clean(text: str) -> None:
    for code in RAW:
        assert code not in text, (code, text)


@given(st.text())
def test_terminal_text_leaves_no_control_character_but_tab_and_newline(text: str) -> None:
    out = terminal_text(text)
    assert CONTROL.search(out) is None
    assert terminal_text(out) == out
    if CONTROL.search(text) is None:
        assert out == text


@pytest.mark.parametrize("argv", [
    ("info",), ("table", "utterances"), ("table", "outcomes"),
    ("table", "utterances", "--format", "markdown"), ("table", "outcomes", "-f", "csv"),
], ids=" ".join)
def test_markup_and_escapes_in_a_recording_are_shown_escaped(
        tmp_path: Path, argv: tuple[str, ...]) -> None:
    path = _hostile(tmp_path / "hostile.mcap")
    proc = _dalog(*argv, str(path))
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    _clean(proc.stdout + proc.stderr)
    assert "S1[/bold]\\x1b[31mRED\\x07" in proc.stdout, proc.stdout


def test_info_shows_escaped_metadata(tmp_path: Path) -> None:
    proc = _dalog("info", str(_hostile(tmp_path / "hostile.mcap")))
    assert proc.returncode == 0, proc.stderr
    assert "note[/]" in proc.stdout and "[red]" in proc.stdout


def test_an_error_naming_hostile_text_is_escaped_too(tmp_path: Path) -> None:
    """A file name with escapes inside the one-line error (and a --lenient warning)
    reaches stderr escaped."""
    path = _hostile(tmp_path / "bad\x1b[2J.mcap", particle="zo")
    for extra in ((), ("--lenient",)):
        proc = _dalog("info", str(path), *extra)
        assert "Traceback" not in proc.stderr
        _clean(proc.stdout + proc.stderr)
        assert "bad\\x1b[2J.mcap" in proc.stderr.splitlines()[0], proc.stderr
        assert "unknown particle 'zo'" in proc.stderr
