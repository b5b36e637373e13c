"""The study station robot's behaviours config: validated, hashed into the metadata the
same whatever the file's layout, and its nee clip regenerable."""

from __future__ import annotations

import io
import json
import wave
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dalog.errors import ParameterError
from dalog.record.drivers import _behaviours as bh

ROBOT = json.loads(resources.files("dalog").joinpath("data", "robot.json").read_text("utf-8"))


def _write(tmp_path: Path, data: dict[str, Any], name: str = "robot.json") -> Path:
    p = tmp_path / name
    p.write_text(json.dumps(data), encoding="utf-8")
    return p


def test_the_builtin_robot_has_a_behaviour_for_every_response() -> None:
    b = bh.load_behaviours()
    assert set(b.motions) == set(bh.MOTIONS) and set(b.speeches) == set(bh.SPEECHES)
    assert b.speeches["nee"].bubble == {"ja": "ねえ", "en": "nee"}
    assert bh.metadata(b) == {"robot_behaviours": bh.digest(b)}
    assert bh.digest(b).startswith("sha256:") and len(bh.digest(b)) == 7 + 64


def test_the_digest_is_of_the_behaviours_not_of_the_files_layout(tmp_path: Path) -> None:
    reordered = dict(reversed(list(ROBOT.items())))
    spaced = tmp_path / "spaced.json"
    spaced.write_text(json.dumps(reordered, indent=7), encoding="utf-8")
    assert bh.digest(bh.load_behaviours(spaced)) == bh.digest(bh.load_behaviours())
    faster = json.loads(json.dumps(ROBOT))
    faster["motions"]["nod"]["keyframes"][1][0] = 140
    assert bh.digest(bh.load_behaviours(_write(tmp_path, faster))) != bh.digest(
        bh.load_behaviours())


def _changed(path: list[str | int], value: object) -> dict[str, Any]:
    data = json.loads(json.dumps(ROBOT))
    node = data
    for key in path[:-1]:
        node = node[key]
    if value is None:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


@pytest.mark.parametrize(("path", "value", "message"), [
    (["motions", "shake"], None, "field 'motions' must name exactly nod, shake, none "
                                 "(missing shake)"),
    (["speeches", "hmm"], {"bubble": {}, "clip": ""}, "(unknown hmm)"),
    (["motions", "nod", "keyframes"], [[10, 0]], "must start at 0 ms"),
    (["motions", "nod", "keyframes"], [[0, 0], [200, 10], [100, 0]], "forward in time"),
    (["motions", "nod", "keyframes"], [[0, 0], [4000, 0]], "past 3000 ms"),
    (["motions", "shake", "keyframes"], [[0, 0], [100, 90]], "turn 90.0 degrees"),
    (["speeches", "nee", "bubble"], {"ja": "ねえ"}, "must give ja, en or nothing"),
    (["speeches", "nee", "clip"], "../x.wav", "plain .wav or .ogg name"),
    (["speeches", "none", "clip"], "nee.wav", "is silence"),
])
def test_a_bad_config_is_one_line_naming_the_field(tmp_path: Path, path: list[str | int],
                                                   value: object, message: str) -> None:
    p = _write(tmp_path, _changed(path, value))
    with pytest.raises(ParameterError) as info:
        bh.load_behaviours(p)
    text = str(info.value)
    assert text.startswith(f"{p}: field '") and message in text and "\n" not in text


def test_unreadable_and_malformed_files(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="cannot read robot behaviours file"):
        bh.load_behaviours(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"about": "x"}', encoding="utf-8")
    with pytest.raises(ParameterError, match="not a valid robot behaviours file"):
        bh.load_behaviours(bad)


def _samples(data: bytes) -> tuple[int, np.ndarray]:
    with wave.open(io.BytesIO(data)) as w:
        assert (w.getnchannels(), w.getsampwidth()) == (1, 2)
        return w.getframerate(), np.frombuffer(w.readframes(w.getnframes()), "<i2")


def test_the_committed_nee_clip_is_what_make_assets_writes() -> None:
    """Within one sample step: numpy's sin may differ in the last bit between CPUs."""
    committed = resources.files("dalog").joinpath("data", "nee.wav").read_bytes()
    rate, got = _samples(committed)
    rate2, want = _samples(bh.nee_clip())
    assert rate == rate2 == 16_000 and len(got) == len(want) == 8000
    assert int(np.abs(got.astype(np.int32) - want).max()) <= 1
    assert 0.3 * 32767 < np.abs(got).max() <= 0.61 * 32767  # audible, not clipped


def test_every_clip_the_builtin_names_is_bundled() -> None:
    for sp in bh.load_behaviours().speeches.values():
        if sp.clip:
            assert resources.files("dalog").joinpath("data", sp.clip).is_file(), sp.clip
