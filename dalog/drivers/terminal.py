"""The operator's terminal: one turn after another, one key where a key will do.

Each turn: the object shown (one key, e.g. ``a`` apple, ``b`` banana), the utterance
(a line: romaji ``ringo da yo``, kana ``りんごだよ`` or English ``is this a banana?``), the
robot's response at once, then the reward (``+`` or ``-``, one key). Before the reward,
``c`` corrects a mis-recognised object or utterance (the robot decides again and both
decisions are recorded). ``q`` ends the session cleanly at any prompt; Ctrl-C too.
A wrong key or an utterance the lexicon cannot parse gets a one-line message and the same
prompt again; nothing wrong is recorded.

On a real terminal keys are read in cbreak mode (no Enter needed); when standard input
is not a terminal, one line is read per key and its first character taken.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO

from dalog import events as ev
from dalog.errors import DalogError
from dalog.session import EndReason, Session


class Quit(Exception):
    """The operator pressed q."""


@dataclass
class TerminalIO:
    """How the driver reads keys and lines and writes text (replaceable in tests)."""

    read_key: Callable[[str], str]
    read_line: Callable[[str], str]
    write: Callable[[str], None]


def _stdin_key(prompt: str, stdin: IO[str], stdout: IO[str]) -> str:
    stdout.write(prompt)
    stdout.flush()
    if stdin.isatty():
        import termios
        import tty

        fd = stdin.fileno()
        old = termios.tcgetattr(fd)
        try:
            tty.setcbreak(fd)
            ch = os.read(fd, 4).decode(errors="replace")[:1]
        finally:
            termios.tcsetattr(fd, termios.TCSADRAIN, old)
        stdout.write(ch + "\n")
        stdout.flush()
        if ch == "\x04":
            raise EOFError
        return ch
    line = stdin.readline()
    if not line:
        raise EOFError
    return line.strip()[:1]


def _stdin_line(prompt: str, stdin: IO[str], stdout: IO[str]) -> str:
    stdout.write(prompt)
    stdout.flush()
    line = stdin.readline()
    if not line:
        raise EOFError
    return line.strip()


def stdio(stdin: IO[str] | None = None, stdout: IO[str] | None = None) -> TerminalIO:
    i = stdin or sys.stdin
    o = stdout or sys.stdout

    def write(text: str) -> None:
        o.write(text)
        o.flush()

    return TerminalIO(read_key=lambda p: _stdin_key(p, i, o),
                      read_line=lambda p: _stdin_line(p, i, o), write=write)


def object_keys(objects: tuple[str, ...]) -> dict[str, str]:
    """One key per object: its first free letter, else a digit (``q``/``c`` reserved)."""
    keys: dict[str, str] = {}
    for i, obj in enumerate(objects):
        key = next((ch for ch in obj if ch.isalpha() and ch not in keys and ch not in "qc"),
                   str(i + 1))
        keys[key] = obj
    return keys


def describe(d: ev.Decision) -> str:
    """The robot's response as the operator sees it."""
    motion = {"nod": "NOD", "shake": "HEAD SHAKE", "none": "no motion"}.get(d.motion, d.motion)
    speech = f', says "{d.speech}"' if d.speech != "none" else ""
    return f"robot: {motion}{speech}"


class TerminalDriver:
    """Runs turns on ``session`` until q, Ctrl-C or end of input."""

    def __init__(self, session: Session, io: TerminalIO) -> None:
        self.s = session
        self.io = io
        self.keys = object_keys(session.core.world.objects)
        self._menu = " ".join(f"[{k}]{o[1:] if o.startswith(k) else ' ' + o}"
                              for k, o in self.keys.items())

    def _ask_object(self, prompt: str) -> str:
        while True:
            key = self.io.read_key(f"{prompt} {self._menu} (q quits) > ").lower()
            if key == "q":
                raise Quit
            if key in self.keys:
                return self.keys[key]
            self.io.write(f"  '{key}' is not an object key; press one of "
                          f"{', '.join(self.keys)}\n")

    def _ask_utterance(self, prompt: str) -> str:
        while True:
            text = self.io.read_line(f"{prompt} > ")
            if text.lower() == "q":
                raise Quit
            try:
                self.s.core.parse_text(text)
                return text
            except DalogError as exc:
                self.io.write(f"  {exc}\n")

    def _correct(self) -> None:
        while True:
            key = self.io.read_key("correct [o]bject or [u]tterance? > ").lower()
            if key == "q":
                raise Quit
            if key in ("o", "u"):
                break
            self.io.write("  press o or u\n")
        if key == "o":
            d = self.s.correct(obj=self._ask_object("object actually shown?"),
                               reason="operator")
        else:
            d = self.s.correct(text=self._ask_utterance("utterance actually said"),
                               reason="operator")
        if d is not None:
            self.io.write(describe(d) + "  (after the correction)\n")

    def turn(self) -> None:
        s = self.s
        self.io.write(f"\n── turn {s.turn + 1} · {s.core.start.participant} · "
                      f"{s.path} ──\n")
        s.perceive(self._ask_object("object shown?"), source="operator")
        d = s.hear(self._ask_utterance("utterance (romaji, kana or English)"))
        self.io.write(describe(d) + "\n")
        while True:
            key = self.io.read_key("reward [+/-]  (c corrects, q quits) > ")
            if key == "q":
                raise Quit
            if key in ("+", "-"):
                s.reward(1 if key == "+" else -1)
                return
            if key == "c":
                self._correct()
                continue
            self.io.write(f"  '{key}' is not a reward; press + or - (c corrects, q quits)\n")

    def run(self) -> EndReason:
        """Run turns; returns the end reason for :meth:`Session.close`."""
        try:
            while True:
                self.turn()
        except Quit:
            return "operator_quit"
        except EOFError:
            return "interrupted"
        except KeyboardInterrupt:
            self.io.write("\n")
            return "interrupted"
