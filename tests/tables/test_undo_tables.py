"""A recording with undone rewards (dalog.Session.undo): its tables keep every event, its
analysis counts only the kept rewards, from the file and from a dataset alike."""

from __future__ import annotations

import itertools
from pathlib import Path

import polars as pl
import pytest
from polars.testing import assert_frame_equal

import dalog
from dalog import analysis as an
from dalog.tables import dataset as ds

# (object, utterance, reward kept, reward mis-keyed first and undone or None)
TURNS = [("apple", "ringo da yo", 1, None), ("banana", "banana desu ka", 1, -1),
         ("apple", "oishi sou da ne", -1, 1), ("banana", "ringo desu ka", 1, None),
         ("apple", "ringo da yo", 1, -1), ("banana", "banana da ne", 1, None)] * 4


def record(path: Path, *, undos: bool) -> Path:
    clock = itertools.count(1_700_000_000_000_000_000, 500_000_000)
    path.parent.mkdir(parents=True, exist_ok=True)
    with dalog.Session(path, participant="U1", learner="stepwise", seed=5,
                       clock=lambda: next(clock)) as s:
        for obj, text, kept, wrong in TURNS:
            s.perceive(obj)
            s.hear(text)
            if undos and wrong is not None:
                s.reward(wrong)
                s.undo(reason="mis-keyed")
            s.reward(kept)
    return path


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("undo")
    return (record(d / "plain" / "u.mcap", undos=False),
            record(d / "undone" / "u.mcap", undos=True))


FUNCS = {"utterances": an.utterance_table, "outcomes": an.outcome_table,
         "curves": lambda t: an.curves(t).sort("block", "state", "action", "turn"),
         "criterion": an.turns_to_criterion, "turns": an.turns, "walk": an.yes_no_walk,
         "tightening": an.tightening, "stages": an.stages}


@pytest.mark.parametrize("name", FUNCS)
def test_the_analysis_of_a_recording_with_undos_counts_only_kept_rewards(
        pair: tuple[Path, Path], tmp_path: Path, name: str) -> None:
    plain, undone = pair
    tables = dalog.load(undone)
    n_undo = sum(w is not None for *_, w in TURNS)
    assert tables.undo.collect().height == n_undo
    assert tables.reward.collect().height == len(TURNS) + n_undo  # nothing is deleted
    assert tables.sessions.collect()["turns"].to_list() == [len(TURNS)]
    want = FUNCS[name](dalog.load(plain))
    assert_frame_equal(FUNCS[name](tables), want)
    ds.append(tmp_path / "ds", [undone])
    assert_frame_equal(FUNCS[name](dalog.load(tmp_path / "ds")), want)
    if name == "utterances":
        assert want["turns"].to_list() == [len(TURNS)]
        assert want.filter(pl.col("file") == "u.mcap").height == 1
