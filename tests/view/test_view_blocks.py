"""A file's view sent in blocks of turns (bounded memory) shows what one block showed.

``dalog.view.sinks.Columns`` sends what it folded every BLOCK_TURNS turns or
BLOCK_POINTS points; these tests shrink both so that a short session spans many blocks,
and compare the .rrd read back (every series point, every log line, every style, the
blueprint) with the session sent as one block. The streamed file (read_session: the
events read from the .mcap twice, never held) is compared with the list of its events.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from pathlib import Path

import pytest

os.environ.setdefault("CI", "1")

from rerun.chunk import RrdReader
from test_view import blueprint_views, read_series, read_styles

from dalog import events as ev
from dalog import view
from dalog.view import files, sinks

from handmade import undo_session

Msgs = list[tuple[ev.Event, int]]


@pytest.fixture(scope="module")
def simulated() -> Msgs:
    from dalog.replication.simulate import simulate

    return simulate("tightening", "stepwise", seed=3, turns=150)


def chunks_per_entity(path: Path) -> Counter[str]:
    """How many chunks with a turn column each entity has in the .rrd."""
    return Counter(chunk.entity_path for chunk in RrdReader(path).stream()
                   if "turn" in chunk.to_record_batch().schema.names)


def save(tmp_path: Path, name: str, msgs: Msgs, compare: Msgs | None = None) -> Path:
    return view.save([view.SessionInput("s.mcap", msgs)], tmp_path / name,
                     compare=view.SessionInput("r.mcap", compare) if compare else None)


def same_view(a: Path, b: Path) -> None:
    assert read_series(a) == read_series(b)
    assert read_styles(a) == read_styles(b)
    def views(p: Path) -> list[str]:  # (in no particular order: their ids are random)
        return sorted(json.dumps(v, sort_keys=True, default=str) for v in blueprint_views(p))

    assert views(a) == views(b)


@pytest.mark.parametrize("turns, points", [(7, 10**9), (10**9, 500), (1, 1)])
def test_blocks_of_turns_show_what_one_block_shows(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, simulated: Msgs,
        turns: int, points: int) -> None:
    whole = save(tmp_path, "whole.rrd", simulated, compare=simulated)
    monkeypatch.setattr(sinks, "BLOCK_TURNS", turns)
    monkeypatch.setattr(sinks, "BLOCK_POINTS", points)
    blocked = save(tmp_path, "blocked.rrd", simulated, compare=simulated)
    same_view(whole, blocked)
    # the blocks were sent as blocks (else this test compares a file with itself)
    assert chunks_per_entity(whole)["/log"] == 1
    assert chunks_per_entity(blocked)["/log"] >= (150 // turns if turns < 150 else 3)


def test_an_undone_reward_at_a_block_boundary_is_taken_back(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    msgs = undo_session()
    whole = save(tmp_path, "whole.rrd", msgs)
    monkeypatch.setattr(sinks, "BLOCK_TURNS", 1)  # a block sent before every turn
    blocked = save(tmp_path, "blocked.rrd", msgs)
    same_view(whole, blocked)
    series, _ = read_series(blocked)
    assert (2, 0.1) not in series["/probabilities/motion/ka/nod"]  # the undone snapshot


def test_a_file_streamed_twice_shows_what_its_events_show(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, simulated: Msgs) -> None:
    from dalog.mcap import write_recording

    write_recording(tmp_path / "s.mcap", simulated)
    session = view.read_session(tmp_path / "s.mcap")
    assert isinstance(session.messages, view.FileMessages)  # not a list of every event
    assert session.start == simulated[0][0]
    listed = save(tmp_path, "listed.rrd", simulated)
    monkeypatch.setattr(sinks, "BLOCK_TURNS", 10)
    streamed = view.save([session], tmp_path / "streamed.rrd")
    same_view(listed, streamed)


def has_footer(path: Path) -> bool:
    """Whether the .rrd ends with rerun's manifest (``store()`` needs it)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (rerun warns of a file without one)
        try:
            RrdReader(path).store()
        except Exception:
            return False
    return True


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_a_session_over_footer_turns_is_saved_without_the_footer_and_shows_the_same(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, simulated: Msgs) -> None:
    small = save(tmp_path, "small.rrd", simulated, compare=simulated)
    assert has_footer(small)  # 2 x 150 turns <= FOOTER_TURNS
    monkeypatch.setattr(files, "FOOTER_TURNS", 299)
    long = save(tmp_path, "long.rrd", simulated, compare=simulated)
    assert not has_footer(long)  # rerun would hold every chunk's metadata for it
    same_view(small, long)
