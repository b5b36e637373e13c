"""The operator's terminal: one turn after another, one key where a key will do.

Each turn: the object shown (one key, e.g. ``a`` apple, ``b`` banana), the utterance
(a line: romaji ``ringo da yo``, kana ``りんごだよ`` or English ``is this a banana?``), the
robot's response at once, then the reward (``+`` or ``-``, one key). Before the robot
answers, the parse is echoed: the content word, the particle and the utterance's Yes/No
label under the world for the object shown, so a mis-recognition is seen at once. Before
the reward, ``c`` corrects a mis-recognised object or utterance (the robot decides again
and both decisions are recorded). After the reward, ``u`` at the next object prompt
undoes it (a mis-keyed + or -): it is recorded as an Undo, the learner goes back to its
state before that reward, and the reward prompt of that turn comes again. ``q`` ends the
session cleanly at any prompt; Ctrl-C too. A wrong key or an utterance the lexicon cannot
parse gets a one-line message and the same prompt again; nothing wrong is recorded.

On a real terminal keys are read in cbreak mode (no Enter needed), and a key typed
before its prompt counts at that prompt (the switch to cbreak mode does not flush the
input); when standard input is not a terminal, one line is read per key and its first
character taken. Every wait for input ends on Ctrl-C or SIGTERM
(:func:`dalog.run.signals.read_ready`).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO

from dalog import events as ev
from dalog.errors import DalogError
from dalog.record.session import EndReason, Session
from dalog.run.signals import fd_of, read_ready
from dalog.world import label


class Quit(Exception):
    """The operator pressed q."""


@dataclass
class TerminalIO:
    """How the driver reads keys and lines and writes text (replaceable in tests)."""

    read_key: Callable[[str], str]
    read_line: Callable[[str], str]
    write: Callable[[str], None]


class _Stdin:
    """The operator's input read through its file descriptor (a real stdin), so that every
    wait on it ends on Ctrl-C or SIGTERM (:func:`dalog.run.signals.read_ready`); a stream
    without one (a test's StringIO) is read as it is. On a terminal a line comes by one
    read (canonical mode) and a key by one read in cbreak mode; elsewhere the bytes are
    split into lines here, and a key is a line's first character."""

    def __init__(self, stream: IO[str]) -> None:
        self.stream = stream
        self.encoding = getattr(stream, "encoding", None) or "utf-8"
        self.fd = fd_of(stream)
        #: keys come at once, in cbreak mode, and are echoed (a terminal we can read)
        self.cbreak = self.fd is not None and stream.isatty()
        self._buf = bytearray()

    def line(self) -> str:
        """The next line with its newline ("" at end of input)."""
        if self.fd is None:
            return self.stream.readline()
        while (nl := self._buf.find(b"\n")) < 0:
            piece = read_ready(self.fd, 1 << 16)
            if not piece:
                nl = len(self._buf) - 1
                break
            self._buf += piece
        raw = bytes(self._buf[:nl + 1])
        del self._buf[:nl + 1]
        return raw.decode(self.encoding, errors="replace")

    def key(self) -> str:
        """One key: at once on a terminal (cbreak mode), else a line's first character;
        EOFError at end of input (Ctrl-D on a terminal)."""
        if not self.cbreak or self.fd is None:
            line = self.line()
            if not line:
                raise EOFError
            return line.strip()[:1]
        import termios
        import tty

        old = termios.tcgetattr(self.fd)
        try:
            tty.setcbreak(self.fd, termios.TCSANOW)  # (not TCSAFLUSH: a key typed ahead counts)
            ch = read_ready(self.fd, 4).decode(errors="replace")[:1]
        finally:
            termios.tcsetattr(self.fd, termios.TCSADRAIN, old)
        if ch == "\x04":
            raise EOFError
        return ch


def _stdin_key(prompt: str, stdin: _Stdin, stdout: IO[str]) -> str:
    stdout.write(prompt)
    stdout.flush()
    ch = stdin.key()
    if stdin.cbreak:
        stdout.write(ch + "\n")
        stdout.flush()
    return ch


def _stdin_line(prompt: str, stdin: _Stdin, stdout: IO[str]) -> str:
    stdout.write(prompt)
    stdout.flush()
    line = stdin.line()
    if not line:
        raise EOFError
    return line.strip()


def stdio(stdin: IO[str] | None = None, stdout: IO[str] | None = None) -> TerminalIO:
    i = _Stdin(stdin or sys.stdin)
    o = stdout or sys.stdout

    def write(text: str) -> None:
        o.write(text)
        o.flush()

    return TerminalIO(read_key=lambda p: _stdin_key(p, i, o),
                      read_line=lambda p: _stdin_line(p, i, o), write=write)


def object_keys(objects: tuple[str, ...]) -> dict[str, str]:
    """One key per object: its first free letter, else a digit (``q``/``c``/``u`` reserved)."""
    keys: dict[str, str] = {}
    for i, obj in enumerate(objects):
        key = next((ch for ch in obj if ch.isalpha() and ch not in keys and ch not in "qcu"),
                   str(i + 1))
        keys[key] = obj
    return keys


def describe(d: ev.Decision) -> str:
    """The robot's response as the operator sees it."""
    motion = {"nod": "NOD", "shake": "HEAD SHAKE", "none": "no motion"}.get(d.motion, d.motion)
    speech = f', says "{d.speech}"' if d.speech != "none" else ""
    return f"robot: {motion}{speech}"


def describe_parse(word: str, particle: str, obj: str, world: ev.World) -> str:
    """The parse of an utterance as the operator sees it, before the robot answers."""
    lab = label(world, obj, word)
    return (f"  heard: word '{word}', particle '{particle}' · a {lab.capitalize()}-utterance "
            f"for the {obj}")


class _Undo(Exception):
    """The operator pressed u at the object prompt."""


class TerminalDriver:
    """Runs turns on ``session`` until q, Ctrl-C or end of input."""

    def __init__(self, session: Session, io: TerminalIO) -> None:
        self.s = session
        self.io = io
        self.keys = object_keys(session.core.world.objects)
        self._menu = " ".join(f"[{k}]{o[1:] if o.startswith(k) else ' ' + o}"
                              for k, o in self.keys.items())

    def _ask_object(self, prompt: str, undo: bool = False) -> str:
        hint = "u undoes the last reward, q quits" if undo else "q quits"
        while True:
            key = self.io.read_key(f"{prompt} {self._menu} ({hint}) > ").lower()
            if key == "q":
                raise Quit
            if key == "u" and undo:
                raise _Undo
            if key in self.keys:
                return self.keys[key]
            self.io.write(f"  '{key}' is not an object key; press one of "
                          f"{', '.join(self.keys)}" + (" (u undoes)" if undo else "") + "\n")

    def _ask_utterance(self, prompt: str, obj: str) -> str:
        """An utterance the lexicon parses; its parse is echoed."""
        while True:
            text = self.io.read_line(f"{prompt} > ")
            if text.lower() == "q":
                raise Quit
            try:
                word, particle = self.s.core.parse_text(text)
            except DalogError as exc:
                self.io.write(f"  {exc}\n")
                continue
            self.io.write(describe_parse(word, particle, obj, self.s.core.world) + "\n")
            return text

    def _object_now(self) -> str:
        obj = self.s.core.current_object
        assert obj is not None  # a correction needs an open turn
        return obj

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
            d = self.s.correct(text=self._ask_utterance("utterance actually said",
                                                        self._object_now()),
                               reason="operator")
        if d is not None:
            self.io.write(describe(d) + "  (after the correction)\n")

    def _await_reward(self) -> None:
        s = self.s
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

    def turn(self) -> None:
        """One turn, or, when ``u`` is pressed at its object prompt, the undo of the last
        reward (the caller then asks for that turn's reward again)."""
        s = self.s
        self.io.write(f"\n── turn {s.turn + 1} · {s.core.start.participant} · "
                      f"{s.path} ──\n")
        try:
            obj = self._ask_object("object shown?", undo=s.can_undo)
        except _Undo:
            u = s.undo(reason="operator")
            self.io.write(f"  undone: the reward of turn {u.turn}; press + or - again "
                          f"for the robot's last response\n")
            d = s.core.last_decision
            if d is not None:
                self.io.write(describe(d) + "\n")
            return
        s.perceive(obj, source="operator")
        d = s.hear(self._ask_utterance("utterance (romaji, kana or English)", obj))
        self.io.write(describe(d) + "\n")
        self._await_reward()

    def run(self) -> EndReason:
        """Run turns; returns the end reason for :meth:`Session.close` (a
        KeyboardInterrupt, Ctrl-C or SIGTERM, is the caller's: it closes the session as
        ``interrupted`` and exits for the signal)."""
        try:
            while True:
                if self.s.core.awaiting_reward:  # after an undo
                    self._await_reward()
                self.turn()
        except Quit:
            return "operator_quit"
        except EOFError:
            return "interrupted"
        except KeyboardInterrupt:  # Ctrl-C or SIGTERM: the caller closes as interrupted
            self.io.write("\n")
            raise
