"""recordings/: the example sessions read, verify, and are what their script makes."""

from __future__ import annotations

from pathlib import Path

import pytest

from dalog import events as ev
from dalog.learners import names as learner_names
from dalog.mcap import open_recording, read_events
from dalog.replay.files import verify_file
from dalog.replication.simulate import simulate
from dalog.teachers import example_personas

RECORDINGS = Path(__file__).resolve().parent.parent / "recordings"
FILES = sorted(RECORDINGS.glob("*.mcap"))


def test_there_is_one_recording_per_persona_and_learner() -> None:
    expected = {f"{p}-{lrn}.mcap" for p in example_personas() for lrn in learner_names()}
    assert {f.name for f in FILES} == expected


def test_the_recordings_stay_small() -> None:
    assert sum(f.stat().st_size for f in FILES) < 2 * 1024 * 1024


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_a_recording_is_finished_verifies_and_is_what_the_script_makes(path: Path) -> None:
    rec = open_recording(path)
    events = [m.event for m in rec.messages()]
    assert rec.finished
    assert verify_file(path).ok
    start = events[0]
    assert isinstance(start, ev.SessionStart) and start.metadata["simulated"] is True
    persona, learner = path.stem.rsplit("-", 1)
    remade = [e for e, _ in simulate(persona, learner, seed=start.seed)]
    assert remade == list(read_events(path)), "recordings/ is stale: run `make recordings`"
