"""Text from recordings made safe for a terminal, at the rendering edge.

A recording is input: its participant id, utterances, metadata and names may hold rich
markup (``S1[/bold]``) or terminal control codes (ANSI escapes such as ``\\x1b[2J``, bell,
backspace, carriage return, bidirectional overrides). Everything a command prints to a
terminal goes through :func:`terminal_text` (control characters shown as visible escapes,
``\\x1b``) and is never parsed as markup (:class:`TerminalConsole`); files
written with ``-o`` keep the exact text.
"""

from __future__ import annotations

import re
from typing import Any, Final

from rich.console import Console
from rich.text import Text

#: C0 controls but tab and newline, DEL, C1 controls, and the bidirectional controls
CONTROL: Final = re.compile(
    "[\x00-\x08\x0b-\x1f\x7f-\x9f\u061c\u200e\u200f\u202a-\u202e\u2066-\u2069]")


def _visible(match: re.Match[str]) -> str:
    code = ord(match.group())
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


def terminal_text(text: str) -> str:
    """``text`` with every control character (but tab and newline) as a visible escape."""
    return CONTROL.sub(_visible, text)


class TerminalConsole(Console):
    """A rich Console for text that comes from recordings: no markup, no emoji codes, no
    highlighting, and every string it renders passed through :func:`terminal_text`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(markup=False, emoji=False, highlight=False, **kwargs)

    def render_str(self, text: str, **kwargs: Any) -> Text:
        kwargs.update(markup=False, emoji=False)
        return super().render_str(terminal_text(text), **kwargs)
