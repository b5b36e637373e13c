"""How the study station's on-screen robot shows a response: the behaviours config.

``dalog/data/robot.json`` (or a file of the same form) says, for every motion of the
learners (``nod``, ``shake``, ``none``), a head rotation about one axis as keyframes
(milliseconds from the start, degrees), linearly interpolated; and for every speech
(``nee``, ``none``), a bubble text per interface language and a bundled sound clip (empty:
silent). The participant page animates from it; its :func:`digest` goes into the
session's metadata, so a recording names the robot its participant saw.

Validation errors are one line naming the file and the field.
"""

from __future__ import annotations

import hashlib
import io
import re
import wave
from importlib import resources
from itertools import pairwise
from pathlib import Path
from typing import Annotated, Final, Literal

import msgspec
import numpy as np

from dalog.errors import ParameterError
from dalog.run.inputs import read_input

MOTIONS: Final = ("nod", "shake", "none")
SPEECHES: Final = ("nee", "none")
LANGUAGES: Final = ("ja", "en")
ROBOT_FILE: Final = "robot.json"
MAX_MS: Final = 3000
MAX_DEGREES: Final = 45.0
METADATA_KEY: Final = "robot_behaviours"
_CLIP: Final = re.compile(r"[a-z0-9_-]{1,40}\.(wav|ogg)")

Keyframe = tuple[Annotated[int, msgspec.Meta(ge=0)], float]


class Motion(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    axis: Literal["pitch", "yaw", "roll"]
    keyframes: tuple[Keyframe, ...]


class Speech(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    bubble: dict[str, str]
    clip: str


class Behaviours(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    about: str
    motions: dict[str, Motion]
    speeches: dict[str, Speech]

    def __hash__(self) -> int:  # dict fields make the generated hash fail
        return hash(digest(self))


def _fail(where: str, fld: str, why: str) -> ParameterError:
    return ParameterError(f"{where}: field '{fld}' {why}")


def validate(b: Behaviours, where: str = "<robot>") -> Behaviours:
    """Every response has a behaviour; keyframes start at 0, go forward in time, stay
    within the bounds; every speech has a bubble in each language or none at all."""
    for names, table, fld in ((MOTIONS, b.motions, "motions"),
                              (SPEECHES, b.speeches, "speeches")):
        missing = [n for n in names if n not in table]
        extra = [n for n in table if n not in names]
        if missing or extra:
            raise _fail(where, fld, f"must name exactly {', '.join(names)}"
                                    + (f" (missing {missing[0]})" if missing else
                                       f" (unknown {extra[0]})"))
    for name, m in b.motions.items():
        fld = f"motions.{name}.keyframes"
        if not m.keyframes or m.keyframes[0][0] != 0:
            raise _fail(where, fld, "must start at 0 ms")
        times = [t for t, _ in m.keyframes]
        if any(b2 <= a for a, b2 in pairwise(times)):
            raise _fail(where, fld, "must go forward in time")
        if times[-1] > MAX_MS:
            raise _fail(where, fld, f"end at {times[-1]} ms, past {MAX_MS} ms")
        bad = [a for _, a in m.keyframes if not abs(a) <= MAX_DEGREES]
        if bad:
            raise _fail(where, fld, f"turn {bad[0]} degrees, past +-{MAX_DEGREES:g}")
    for name, sp in b.speeches.items():
        fld = f"speeches.{name}"
        if sp.bubble and set(sp.bubble) != set(LANGUAGES):
            raise _fail(where, f"{fld}.bubble", f"must give {', '.join(LANGUAGES)} or nothing")
        if sp.clip and not _CLIP.fullmatch(sp.clip):
            raise _fail(where, f"{fld}.clip", f"must be a plain .wav or .ogg name (got "
                                              f"{sp.clip!r})")
        if name == "none" and (sp.bubble or sp.clip):
            raise _fail(where, fld, "is silence: no bubble, no clip")
    return b


def digest(b: Behaviours) -> str:
    """``sha256:<hex>`` of the config's canonical JSON (keys sorted): the same behaviours
    give the same digest whatever the file's layout."""
    canonical = msgspec.json.encode(msgspec.to_builtins(b), order="sorted")
    return "sha256:" + hashlib.sha256(canonical).hexdigest()


def _decode(raw: bytes, where: str) -> Behaviours:
    try:
        b = msgspec.json.decode(raw, type=Behaviours)
    except (msgspec.ValidationError, msgspec.DecodeError) as exc:
        raise ParameterError(f"{where}: not a valid robot behaviours file: {exc}") from None
    return validate(b, where)


def load_behaviours(path: str | Path | None = None) -> Behaviours:
    """The built-in behaviours, or a file of the same form."""
    if path is None:
        raw = resources.files("dalog").joinpath("data", ROBOT_FILE).read_bytes()
        return _decode(raw, f"dalog/data/{ROBOT_FILE}")
    p = Path(path)
    return _decode(read_input(p, "robot behaviours", ParameterError), str(p))


def metadata(b: Behaviours) -> dict[str, str]:
    """What a study session's ``SessionStart.metadata`` records of the robot."""
    return {METADATA_KEY: digest(b)}


# --------------------------------------------------------------------------- the nee clip

CLIP_RATE: Final = 16_000


def nee_clip(rate: int = CLIP_RATE) -> bytes:
    """The bundled *nee* (``dalog/data/nee.wav``, written by ``make assets``): 0.5 s of a
    synthetic voice, mono 16-bit PCM, a pure function of ``rate`` (the same bytes on every
    machine; a test holds the committed file equal to it).

    A source-filter sketch: harmonics of a pitch that rises from 190 to 230 Hz, weighted
    by a nasal resonance (250 Hz) for the /n/ of the first 90 ms, then by the formants of
    a long /e/ (450 and 1,900 Hz), under a smooth attack and release."""
    t = np.arange(int(0.5 * rate)) / rate
    f0 = 190.0 + 40.0 * t / t[-1]
    phase = 2 * np.pi * np.cumsum(f0) / rate
    nasal = np.clip((0.09 - t) / 0.03, 0.0, 1.0)  # 1 during /n/, fading into /e/
    out = np.zeros_like(t)
    for k in range(1, 40):
        freq = k * f0
        vowel = np.exp(-((freq - 450.0) / 120.0) ** 2) + 0.6 * np.exp(
            -((freq - 1900.0) / 200.0) ** 2)
        nose = np.exp(-((freq - 250.0) / 80.0) ** 2)
        out += (nasal * nose + (1 - nasal) * vowel) * np.sin(k * phase) / np.sqrt(k)
    envelope = np.minimum(1.0, t / 0.03) * np.minimum(1.0, (t[-1] - t) / 0.12)
    out *= envelope * (0.6 / max(float(np.abs(out).max()), 1e-9))
    pcm = np.round(out * 32767).astype("<i2").tobytes()
    buf = io.BytesIO()
    with wave.open(buf, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(pcm)
    return buf.getvalue()


def main() -> None:
    """``python -m dalog.record.drivers._behaviours``: write ``dalog/data/nee.wav``."""
    target = Path(__file__).resolve().parents[2] / "data" / "nee.wav"
    target.write_bytes(nee_clip())
    print(target)


if __name__ == "__main__":
    main()
