"""Colours, names and text of the rerun view (no rerun import here).

* Every action (and content word) has one colour in every plot (:func:`color_of`). A
  split state's series are shades of its action's colour that differ clearly from the
  parent's and from each other: the Yes-utterance state darker (:func:`variant_color`),
  the No-utterance state lighter, each with its own marker (circle, cross).
* The Figs. 8-10 tabs colour by state instead, as the paper: blue circles before the
  split, brown diamonds for the Yes-utterance state, green crosses for the No-utterance
  state (:data:`PAPER_VARIANTS`).
* A compared session (``--compare``) is drawn in the same hues, paler and thinner, its
  names suffixed with its role (:func:`compare_color`).

Text (:class:`TextMode`): the native viewer shows utterances as recorded, kana included,
with their romaji beside (it needs a CJK font: Debian's ``fonts-noto-cjk``). The headless
viewer, used for screenshots, panics on a glyph its only font lacks, so the screenshot
mode replaces such text by the romaji of its parse (:func:`utterance_text`).
"""

from __future__ import annotations

import zlib
from enum import StrEnum
from typing import Final, Literal

Rgb = tuple[int, int, int]
Marker = Literal["circle", "cross", "diamond", "up", "square"]

#: One colour per action (and per content word), the same in every plot.
ACTION_COLORS: Final[dict[str, Rgb]] = {
    "nod": (0, 170, 120),
    "shake": (230, 85, 20),
    "none": (150, 150, 150),
    "nee": (220, 120, 190),
    "memorize": (90, 180, 240),
    "recall": (240, 170, 0),
    "consistent": (60, 130, 230),
    "inconsistent": (240, 200, 40),
    "apple": (230, 70, 60),
    "banana": (240, 210, 50),
    "tasty": (180, 120, 230),
}
_PALETTE: Final[tuple[Rgb, ...]] = (
    (86, 180, 233), (0, 158, 115), (240, 228, 66), (0, 114, 178), (213, 94, 0),
    (204, 121, 167), (230, 159, 0), (170, 170, 170),
)
POSITIVE: Final[Rgb] = (60, 140, 255)  # reward +1: blue circle (Fig. 3)
NEGATIVE: Final[Rgb] = (235, 50, 50)  # reward -1: red triangle (Fig. 3)
FIXED: Final[Rgb] = (60, 190, 90)  # Fig. 3's green line: the fixed process
SPLIT_COLOR: Final[Rgb] = (255, 255, 255)
START: Final[Rgb] = (140, 140, 140)  # Fig. 3: the walk's start at (0, 0)
LEVEL_COLORS: Final[dict[str, Rgb]] = {
    "WARN": (240, 200, 40), "SPLIT": (230, 110, 230), "POLICY": (90, 200, 240)}
DEFAULT_TEXT: Final[Rgb] = (210, 210, 210)

#: Figs. 8-10: variant ("", "yes", "no") -> (colour, marker, name), after the paper.
PAPER_VARIANTS: Final[dict[str, tuple[Rgb, Marker, str]]] = {
    "": ((70, 130, 255), "circle", "before split"),
    "yes": ((190, 120, 50), "diamond", "Yes-utterances"),
    "no": ((60, 190, 90), "cross", "No-utterances"),
}
VARIANT_NAMES: Final = {"": "", "yes": "Yes-U", "no": "No-U"}
VARIANT_MARKERS: Final[dict[str, Marker]] = {"yes": "circle", "no": "cross"}


def color_of(name: str) -> Rgb:
    """The fixed colour of an action or word (a stable palette entry if unknown)."""
    c = ACTION_COLORS.get(name)
    return c if c is not None else _PALETTE[zlib.crc32(name.encode()) % len(_PALETTE)]


def _mix(c: Rgb, other: Rgb, t: float) -> Rgb:
    r, g, b = (round(x + (y - x) * t) for x, y in zip(c, other, strict=True))
    return (r, g, b)


def variant_color(action: str, variant: str) -> Rgb:
    """The action's colour for a state variant (:func:`shade`)."""
    return shade(color_of(action), variant)


def shade(base: Rgb, variant: str) -> Rgb:
    """``base`` for a state variant: itself before a split, darker for the Yes-utterance
    state, lighter for the No-utterance state."""
    if variant == "yes":
        return _mix(base, (0, 0, 0), 0.45)
    if variant == "no":
        return _mix(base, (255, 255, 255), 0.55)
    return base


def compare_color(c: Rgb) -> Rgb:
    """A compared session's shade of ``c``: paler."""
    return _mix(c, (255, 255, 255), 0.5)


def rgba(c: Rgb) -> int:
    """``c`` as rerun's packed 0xRRGGBBAA."""
    return (c[0] << 24) | (c[1] << 16) | (c[2] << 8) | 0xFF


def state_variant(state: str) -> tuple[str, str]:
    """``ka_yes`` -> (``ka``, ``yes``); ``ka`` -> (``ka``, ``""``)."""
    head, _, tail = state.rpartition("_")
    if head and tail in ("yes", "no"):
        return head, tail
    return state, ""


# ------------------------------------------------------------------------------ text


class TextMode(StrEnum):
    """How utterance text is shown: as recorded (kana + romaji), or romaji only."""

    native = "native"
    romaji = "romaji"


#: Characters the viewer's only font (Inter) is known to draw beyond Latin, Greek and
#: Cyrillic; the headless viewer panics on a glyph it lacks (e.g. kana, U+2715).
_SAFE_SYMBOLS: Final = frozenset(
    "\u25cf\u25b2\u25bc\u25c6\u00d7\u2212\u2713\u2717\u2192\u2026\u2248")


def safe_text(text: str) -> str:
    """``text`` with every character the viewer's own font may lack replaced by ``?``."""
    if text.isascii():
        return text
    return "".join(c if ord(c) < 0x530 or 0x2000 <= ord(c) <= 0x206F or c in _SAFE_SYMBOLS
                   else "?" for c in text)


def shown_text(text: str, mode: TextMode) -> str:
    """Any text as ``mode`` shows it (romaji mode: :func:`safe_text`)."""
    return text if mode is TextMode.native else safe_text(text)


def _romaji(word: str | None, particle: str | None) -> str | None:
    if not (word and particle):
        return None
    from dalog.errors import DalogError
    from dalog.world.lexicon import surface

    try:
        return surface(word, particle)
    except (DalogError, KeyError):
        return None


def utterance_text(text: str, word: str | None = None, particle: str | None = None,
                   mode: TextMode = TextMode.native) -> str:
    """An utterance as the viewer shows it.

    native: as recorded, and for text beyond what the viewer's own font draws (kana,
    kanji) the romaji of the parsed (word, particle) beside it: ``りんごだよ (ringo da yo)``.
    romaji: such text becomes that romaji, marked ``[kana]`` (``(non-Latin text)`` when
    there is no parse to spell).
    """
    if safe_text(text) == text:
        return text
    romaji = _romaji(word, particle)
    if mode is TextMode.native:
        return f"{text} ({romaji})" if romaji else text
    return f"{romaji} [kana]" if romaji else "(non-Latin text)"
