"""The replay's one-pass bookkeeping agrees with the plain definitions it replaced.

``replay_stream`` computes log times and its summary while deriving, and ``replay_file``
pauses the cyclic garbage collector; these tests pin them to the straightforward
definitions (log times by input order, :func:`summarize_replay` over both streams) and
check that the collector's state is restored.
"""

from __future__ import annotations

import gc
from collections.abc import Sequence
from pathlib import Path

import pytest

from dalog import events as ev
from dalog.errors import DalogError
from dalog.learners.rng import uniform, uniforms
from dalog.mcap import write_recording
from dalog.reduce.fold import derive_groups, derive_with_report
from dalog.replay.files import Timed, replay_file, replay_stream, summarize_replay
from dalog.replication.simulate import simulate

CASES = [
    ("stepwise", {}, {"alpha": "0.2"}),
    ("stepwise", {"perception_error": 0.3, "utterance_error": 0.3}, {"tau": "0.05"}),
    ("switching", {}, {"alpha": "0.3"}),
    ("switching", {"perception_error": 0.3, "utterance_error": 0.3}, {}),
]


def _times_by_input_order(timed: Sequence[Timed], stream: Sequence[ev.Event]) -> list[Timed]:
    """Inputs keep their recorded log times; derived events take their input's."""
    input_times = [t for e, t in timed if ev.is_input(e)]
    out: list[Timed] = []
    i = -1
    for e in stream:
        if ev.is_input(e):
            i += 1
        out.append((e, input_times[i]))
    return out


@pytest.mark.parametrize(("learner", "persona", "overrides"), CASES)
def test_times_and_summary_equal_their_plain_definitions(
        learner: str, persona: dict[str, float], overrides: dict[str, str]) -> None:
    timed = simulate("patient", learner, seed=4, turns=150, persona_overrides=persona or None)
    events = [e for e, _ in timed]
    out, summary = replay_stream(timed, source="x.mcap", source_sha256="0" * 64,
                                 overrides=overrides)
    stream = [e for e, _ in out]
    expected, report = derive_with_report(events, params=dict(overrides) or None, forced=True)
    assert stream[1:] == expected[1:]
    assert out == _times_by_input_order(timed, stream)
    assert summary == summarize_replay("x.mcap", events, stream, summary.changed, report)


def test_groups_flatten_to_the_derived_stream() -> None:
    events = [e for e, _ in simulate("patient", "stepwise", seed=2, turns=60)]
    groups, tally = derive_groups(events, params={"alpha": 0.3}, forced=True)
    flat: list[ev.Event] = []
    positions = []
    for e, derived, pos in groups:
        flat.append(e)
        flat.extend(derived)
        positions.append(pos)
    stream, report = derive_with_report(events, params={"alpha": 0.3}, forced=True)
    assert flat == stream
    assert tally.report() == report
    assert positions == [i for i, e in enumerate(events) if ev.is_input(e)]


def test_replay_file_restores_the_garbage_collector(tmp_path: Path) -> None:
    src = tmp_path / "src.mcap"
    write_recording(src, simulate("patient", "stepwise", seed=1, turns=20))
    assert gc.isenabled()
    replay_file(src, tmp_path / "a.mcap", overrides={"alpha": "0.2"})
    assert gc.isenabled()
    with pytest.raises(DalogError):
        replay_file(src, tmp_path / "b.mcap", overrides={"alpha": "2"})
    assert gc.isenabled()
    gc.disable()
    try:
        replay_file(src, tmp_path / "c.mcap", overrides={"alpha": "0.2"})
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_uniforms_equal_uniform_per_block() -> None:
    blocks = ("memory", "motion", "speech", "process", "x")
    for seed, turn in ((0, 0), (1, 2), (2**63 - 1, 10**6), (2**64 - 1, 2**64 - 1)):
        assert uniforms(seed, turn, blocks) == [
            uniform(seed, turn, b) for b in blocks]
    with pytest.raises(DalogError, match="seed"):
        uniforms(-1, 0, ("motion",))
