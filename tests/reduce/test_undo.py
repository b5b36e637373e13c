"""Undo: a mis-keyed reward taken back before the next turn, recorded, never deleted.

Protects: the turn protocol's rules for Undo; that a fold over a stream with undone
rewards equals a fold over the same inputs without them (the learner really returns to
its state before the reward); that replays renumber ``undone_seq``; that a live recording
with an undo verifies, replays (also teacher-forced) and counts only kept rewards.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import msgspec
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dalog import Session
from dalog import events as ev
from dalog.errors import ProtocolError
from dalog.learners import get
from dalog.mcap import read_events
from dalog.reduce.fold import derive, fold
from dalog.replay.files import replay_file, verify_file
from dalog.world.protocol import kept_rewards, without_undone

from scripted import NoWithYoTeacher, YesOnlyNodTeacher, run_closed_loop


def _with_undos(events: list[ev.Event], picks: list[int], flips: list[int]
                ) -> tuple[list[ev.Event], list[ev.Event]]:
    """Inputs of ``events`` with an undone wrong reward inserted before some rewards.

    Returns (inputs with the mis-keyed reward and its Undo, the same inputs without them),
    both numbered as a recording is (derived events take seq s+1.., re-derived by fold).
    """
    start = events[0]
    assert isinstance(start, ev.SessionStart)
    lrn = get(start.learner)
    with_undo: list[ev.Event] = []
    plain: list[ev.Event] = []
    rewards = 0
    for e in events[1:]:
        if not ev.is_input(e):
            continue
        if isinstance(e, ev.Reward):
            rewards += 1
            k = picks.count(rewards)
            for j in range(k):  # k mis-keyed rewards, each undone, before the real one
                value = e.value if flips[(rewards + j) % len(flips)] else -e.value
                with_undo.append(msgspec.structs.replace(e, value=value))
                with_undo.append(ev.Undo(seq=0, turn=e.turn, undone_seq=0))
        with_undo.append(e)
        plain.append(e)
    return _numbered(lrn, start, with_undo), _numbered(lrn, start, plain)


def _numbered(lrn: object, start: ev.SessionStart, inputs: list[ev.Event]) -> list[ev.Event]:
    """``inputs`` renumbered as a recording: each input takes the next free seq after the
    previous input's derived events; an Undo names the seq of the reward before it."""
    learner = get(start.learner)
    state = learner.init(start)
    out: list[ev.Event] = [start]
    seq = 1
    last_reward = -1
    for e in inputs:
        e = msgspec.structs.replace(e, seq=seq)
        if isinstance(e, ev.Undo):
            e = msgspec.structs.replace(e, undone_seq=last_reward)
        if isinstance(e, ev.Reward):
            last_reward = seq
        state, derived = learner.step(state, e)
        out.append(e)
        out.extend(derived)
        seq = (derived[-1].seq if derived else e.seq) + 1
    return out


def _inputs(events: list[ev.Event]) -> list[ev.Event]:
    """The inputs after the session start."""
    return [e for e in events if ev.is_input(e) and not isinstance(e, ev.SessionStart)]


def _without_undone_derived(events: list[ev.Event]) -> list[ev.Event]:
    return [e for e in without_undone(events) if not ev.is_input(e)]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(learner=st.sampled_from(["stepwise", "switching"]), seed=st.integers(0, 2**20),
       turns=st.integers(1, 25), picks=st.lists(st.integers(1, 25), max_size=8),
       flips=st.lists(st.booleans(), min_size=1, max_size=5))
def test_a_fold_with_undone_rewards_equals_a_fold_without_them(
        learner: str, seed: int, turns: int, picks: list[int], flips: list[bool]) -> None:
    teacher = NoWithYoTeacher() if seed % 2 else YesOnlyNodTeacher()
    events, _ = run_closed_loop(learner, teacher, seed, turns)
    undone, plain = _with_undos(events, picks, [int(f) for f in flips])
    start = events[0]
    assert isinstance(start, ev.SessionStart)
    derived_undone = fold(start, _inputs(undone))
    derived_plain = fold(start, _inputs(plain))
    # the derived events of the kept inputs, compared without seq (numbering differs)
    kept = _without_undone_derived(undone)
    assert [ev.without_seq(e) for e in kept] == [ev.without_seq(e) for e in derived_plain]
    undos = [e for e in undone if isinstance(e, ev.Undo)]
    assert len(undos) == sum(picks.count(r) for r in range(1, turns + 1))
    # a recording's fold reproduces it exactly, undos included
    assert derived_undone == [e for e in undone if not ev.is_input(e)]
    # the stream without its undone rewards is the plain stream but for seq numbers
    assert [ev.without_seq(e) for e in without_undone(undone)] == [
        ev.without_seq(e) for e in plain]
    assert [r.value for r in kept_rewards(undone)] == [
        e.value for e in plain if isinstance(e, ev.Reward)]


@settings(max_examples=30, deadline=None)
@given(learner=st.sampled_from(["stepwise", "switching"]), seed=st.integers(0, 2**20),
       turns=st.integers(1, 12), picks=st.lists(st.integers(1, 12), min_size=1, max_size=4))
def test_an_undo_shows_the_tables_of_before_its_reward(learner: str, seed: int, turns: int,
                                                      picks: list[int]) -> None:
    events, _ = run_closed_loop(learner, NoWithYoTeacher(), seed, turns)
    undone, _ = _with_undos(events, picks, [0])
    start = undone[0]
    assert isinstance(start, ev.SessionStart)
    lrn = get(learner)
    current = {s.block: s.states for s in lrn.snapshots(lrn.init(start), 0, 0)}
    before: dict[str, object] = {}
    undos = 0
    for i, e in enumerate(undone):
        if isinstance(e, ev.Reward):
            before = dict(current)
        elif isinstance(e, ev.Undo):
            undos += 1
            shown = undone[i + 1:i + 1 + len(lrn.blocks)]
            assert [s.block for s in shown] == list(lrn.blocks)  # type: ignore[attr-defined]
            assert {s.block: s.states for s in shown} == before  # type: ignore[attr-defined]
        elif isinstance(e, ev.QSnapshot):
            current[e.block] = e.states
    assert undos == sum(1 for r in range(1, turns + 1) for _ in range(picks.count(r)))


def _clock() -> itertools.count[int]:
    return itertools.count(1_700_000_000_000_000_000, 250_000_000)


def _session(path: Path, **kw: object) -> Session:
    c = _clock()
    return Session(path, participant="U1", seed=7, clock=lambda: next(c), **kw)  # type: ignore[arg-type]


def _record_with_undo(path: Path, learner: str = "stepwise") -> None:
    with _session(path, learner=learner) as s:
        s.perceive("apple")
        s.hear("ringo da yo")
        s.reward(1)
        s.perceive("banana")
        s.hear("ringo desu ka")
        s.reward(1)        # mis-keyed
        u = s.undo(reason="mis-keyed")
        assert u.turn == 2 and not s.can_undo
        s.correct(text="banana desu ka", reason="misheard")  # allowed again
        s.reward(-1)
        s.perceive("apple")
        s.hear("banana da ne")
        s.reward(-1)


@pytest.mark.parametrize("learner", ["stepwise", "switching"])
def test_a_recording_with_an_undone_reward_verifies_replays_and_counts_kept_rewards(
        tmp_path: Path, learner: str) -> None:
    f = tmp_path / "u.mcap"
    _record_with_undo(f, learner)
    recorded = list(read_events(f))
    undo = next(e for e in recorded if isinstance(e, ev.Undo))
    undone = next(e for e in recorded if e.seq == undo.undone_seq)
    assert isinstance(undone, ev.Reward) and undone.value == 1 and undone.turn == 2
    assert sum(isinstance(e, ev.Reward) for e in recorded) == 4  # nothing deleted
    assert [r.turn for r in kept_rewards(recorded)] == [1, 2, 3]
    end = recorded[-1]
    assert isinstance(end, ev.SessionEnd) and end.turns == 3
    assert verify_file(f).ok
    out = tmp_path / "r.mcap"
    summary = replay_file(f, out, overrides={"alpha": "0.3"})  # teacher-forced
    assert summary.turns == 3
    replayed = list(read_events(out))
    undo2 = next(e for e in replayed if isinstance(e, ev.Undo))
    target = next(e for e in replayed if e.seq == undo2.undone_seq)
    assert isinstance(target, ev.Reward) and target.turn == 2 and target.value == 1
    assert verify_file(out).ok
    # an unchanged re-reduction reproduces the recording, the undo's snapshots included
    assert list(derive(recorded)) == recorded


def test_a_renumbering_replay_points_undone_seq_at_the_new_seq(tmp_path: Path) -> None:
    f = tmp_path / "u.mcap"
    _record_with_undo(f)
    recorded = list(read_events(f))
    # drop the derived events: derive() renumbers every input
    replayed = list(derive([e for e in recorded if ev.is_input(e)]))
    assert replayed == recorded


@pytest.mark.filterwarnings("ignore::dalog.mcap.UnfinishedRecordingWarning")
@pytest.mark.parametrize("steps, message", [
    (["undo"], "nothing to undo"),
    (["perceive", "hear", "undo"], "nothing to undo"),
    (["perceive", "hear", "reward", "perceive", "undo"], "has begun"),
    (["perceive", "hear", "reward", "undo", "undo"], "nothing to undo"),
    (["perceive", "hear", "reward", "undo", "perceive"], "awaits its reward"),
])
def test_undo_is_refused_out_of_turn_and_records_nothing(
        tmp_path: Path, steps: list[str], message: str) -> None:
    f = tmp_path / "s.mcap"
    with _session(f) as s:
        actions = {"perceive": lambda: s.perceive("apple"),
                   "hear": lambda: s.hear("ringo da yo"), "reward": lambda: s.reward(1),
                   "undo": lambda: s.undo()}
        for step in steps[:-1]:
            actions[step]()
        before = len(list(read_events(f)))
        with pytest.raises(ProtocolError, match=message):
            actions[steps[-1]]()
        assert len(list(read_events(f))) == before


def test_a_recorded_undo_out_of_place_is_refused_naming_turn_and_seq() -> None:
    events, _ = run_closed_loop("switching", YesOnlyNodTeacher(), 3, 2)
    start = events[0]
    assert isinstance(start, ev.SessionStart)
    inputs = _inputs(events)
    reward = next(e for e in inputs if isinstance(e, ev.Reward))
    bad = ev.Undo(seq=999, turn=reward.turn, undone_seq=reward.seq + 1)
    at = inputs.index(reward) + 1
    with pytest.raises(ProtocolError, match=r"undo at turn 1 \(seq 999\).*undoes seq"):
        fold(start, [*inputs[:at], bad, *inputs[at:]])
    late = ev.Undo(seq=999, turn=reward.turn, undone_seq=reward.seq)
    with pytest.raises(ProtocolError, match="next turn has begun"):
        fold(start, [*inputs[:at + 1], late, *inputs[at + 1:]])


def test_without_undone_streams_lazily() -> None:
    """It holds one reward group at a time: an endless stream of kept turns flows."""
    events, _ = run_closed_loop("stepwise", YesOnlyNodTeacher(), 5, 30)
    source = iter(events)
    kept = without_undone(source)
    first = [next(kept) for _ in range(10)]
    assert first == events[:10]
    # it has read no further than the group after the last event it gave
    assert sum(1 for _ in source) >= len(events) - 10 - 8


@pytest.mark.parametrize("every", [3, 4096])
def test_the_sessions_index_counts_a_turn_whose_reward_was_undone_once(
        tmp_path: Path, every: int) -> None:
    """``turns`` of the sessions table is rewards not undone, also when the builder
    spills between a reward and its undo (``every`` events at a time)."""
    import polars as pl

    from dalog.mcap import read_messages
    from dalog.tables.export import TableBuilder

    f = tmp_path / "u.mcap"
    _record_with_undo(f, "stepwise")
    spilled: list[dict[str, pl.DataFrame]] = []
    build = TableBuilder(spilled.append, every=every)
    build.add(((m.event, m.log_time_ns) for m in read_messages(f)), file=f.name)
    row = build.frames(["sessions"])["sessions"].row(0, named=True)
    assert row["turns"] == 3
    rewards = sum(len(s["reward"]) for s in spilled) + len(build.rows["reward"])
    assert rewards == 4  # the undone reward is a row all the same


def test_diff_counts_the_kept_turns_of_a_recording_with_an_undone_reward(
        tmp_path: Path) -> None:
    """dalog diff's turns are rewards not undone (3 of 4 here), read as a stream."""
    from dalog.replay.files import diff_files

    f = tmp_path / "u.mcap"
    _record_with_undo(f, "stepwise")
    out = tmp_path / "r.mcap"
    replay_file(f, out, overrides={"alpha": "0.3"})
    d = diff_files(f, out)
    assert d.turns == 3 and d.first_choice_difference is None
