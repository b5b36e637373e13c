"""Re-reduction: replay with other parameters, verify, diff (library and CLI)."""

from __future__ import annotations

import hashlib
import os
import re
import subprocess
import sys
from pathlib import Path

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dalog import events as ev
from dalog.errors import (
    DalogError,
    FileFormatError,
    OutputExistsError,
    ParameterError,
    ProtocolError,
)
from dalog.mcap import ProtocolViolationWarning, read_events, read_messages, write_recording
from dalog.reduce.check import RULES, lenient_reads
from dalog.replay.files import diff_files, replay_file, verify_file

from sessions import record_session

DALOG = [sys.executable, "-m", "dalog"]
ENV = {**os.environ, "CI": "1", "COLUMNS": "200"}


@pytest.fixture(scope="module")
def stepwise_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record_session(tmp_path_factory.mktemp("rec") / "stepwise.mcap", turns=80)


@pytest.fixture(scope="module")
def switching_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record_session(tmp_path_factory.mktemp("rec") / "switching.mcap",
                          learner="switching", turns=60)


def _derived(path: Path) -> list[ev.Event]:
    return [e for e in read_events(path) if not ev.is_input(e)]


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_the_example_session_has_splits_to_compare(stepwise_file: Path) -> None:
    assert any(isinstance(e, ev.StateSplit) for e in read_events(stepwise_file))


@pytest.mark.parametrize("which", ["stepwise_file", "switching_file"])
def test_replay_with_unchanged_parameters_reproduces_the_derived_events(
        which: str, request: pytest.FixtureRequest, tmp_path: Path) -> None:
    src: Path = request.getfixturevalue(which)
    out = tmp_path / "same.mcap"
    summary = replay_file(src, out)
    assert summary.divergences == 0 and summary.first_divergence is None
    assert summary.changed == {}
    assert _derived(out) == _derived(src)
    inputs = [ev.without_seq(e) for e in read_events(src) if ev.is_input(e)][1:]
    assert [ev.without_seq(e) for e in read_events(out) if ev.is_input(e)][1:] == inputs
    # inputs keep their log times; derived events take their input's
    src_times = [m.log_time_ns for m in read_messages(src) if ev.is_input(m.event)]
    assert [m.log_time_ns for m in read_messages(out) if ev.is_input(m.event)] == src_times


def test_replay_records_its_provenance(stepwise_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "a02.mcap"
    replay_file(stepwise_file, out, overrides={"alpha": "0.2"})
    start = next(read_events(out))
    assert isinstance(start, ev.SessionStart)
    prov = start.metadata["replay"]
    assert prov["source"] == stepwise_file.name
    assert prov["source_sha256"] == _sha(stepwise_file)
    assert prov["changed"] == {"alpha": {"old": 0.1, "new": 0.2}}
    assert start.params["alpha"] == 0.2


def test_two_replays_are_byte_identical_also_from_another_process(
        stepwise_file: Path, tmp_path: Path) -> None:
    a, b, c = tmp_path / "a.mcap", tmp_path / "b.mcap", tmp_path / "c.mcap"
    replay_file(stepwise_file, a, overrides={"tau": "0.3", "split_threshold": "0.7"})
    replay_file(stepwise_file, b, overrides={"split_threshold": "0.7", "tau": "0.3"})
    proc = subprocess.run([*DALOG, "replay", str(stepwise_file), "-o", str(c), "--set",
                           "tau=0.3", "--set", "split_threshold=0.7"],
                          capture_output=True, text=True, env={**ENV, "PYTHONHASHSEED": "77"})
    assert proc.returncode == 0, proc.stderr
    assert _sha(a) == _sha(b) == _sha(c)
    assert "divergences" in proc.stdout


def test_a_threshold_above_every_chosen_probability_gives_no_splits(
        stepwise_file: Path, tmp_path: Path) -> None:
    decisions = [e for e in read_events(stepwise_file) if isinstance(e, ev.Decision)]
    top = max(c.probabilities[c.action] for d in decisions for c in d.blocks.values())
    assert top < 0.9999
    out = tmp_path / "nosplit.mcap"
    summary = replay_file(stepwise_file, out, overrides={"split_threshold": "0.9999"})
    assert summary.splits_old and not summary.splits_new
    assert not any(isinstance(e, ev.StateSplit | ev.PolicyChange) for e in read_events(out))


def test_a_lower_temperature_changes_probabilities_and_is_counted_as_divergence(
        stepwise_file: Path, tmp_path: Path) -> None:
    summary = replay_file(stepwise_file, tmp_path / "t.mcap", overrides={"tau": "0.05"})
    assert summary.divergences > 0 and summary.first_divergence is not None
    changed = [(o, n) for *_k, o, n in summary.final if o is not None and n is not None
               and abs(o - n) > 1e-6]
    assert changed


def test_verify_accepts_recordings_and_their_replays(stepwise_file: Path,
                                                     switching_file: Path,
                                                     tmp_path: Path) -> None:
    out = tmp_path / "r.mcap"
    replay_file(stepwise_file, out, overrides={"alpha": "0.3"})
    for f in (stepwise_file, switching_file, out):
        r = verify_file(f)
        assert r.ok, r.mismatch


def _tamper(src: Path, dst: Path, change: type[ev.Event]) -> None:
    done = False
    out = []
    for m in read_messages(src):
        e = m.event
        if not done and isinstance(e, ev.QSnapshot) and change is ev.QSnapshot and e.turn > 5:
            state = next(iter(e.states))
            action = next(iter(e.states[state]))
            av = e.states[state][action]
            states = {**e.states, state: {**e.states[state],
                                          action: ev.ActionValue(q=av.q + 1e-9, p=av.p)}}
            e, done = msgspec.structs.replace(e, states=states), True
        elif not done and isinstance(e, ev.Decision) and change is ev.Decision and e.turn > 5:
            e = msgspec.structs.replace(e, motion="shake" if e.motion != "shake" else "nod")
            done = True
        out.append((e, m.log_time_ns))
    write_recording(dst, out, mode="bulk")


@pytest.mark.parametrize("change, field", [(ev.QSnapshot, "states."), (ev.Decision, "motion")])
def test_verify_catches_a_tampered_file_and_names_the_field(
        stepwise_file: Path, tmp_path: Path, change: type[ev.Event], field: str) -> None:
    bad = tmp_path / "bad.mcap"
    _tamper(stepwise_file, bad, change)
    r = verify_file(bad)
    assert not r.ok and r.mismatch is not None
    assert r.mismatch.field.startswith(field)
    assert r.mismatch.topic == ev.TOPICS[change]
    proc = subprocess.run([*DALOG, "verify", str(stepwise_file), str(bad)],
                          capture_output=True, text=True, env=ENV)
    assert proc.returncode == 1
    assert "OK" in proc.stdout and "MISMATCH" in proc.stdout and field.rstrip(".") in proc.stdout


@pytest.mark.filterwarnings("ignore::dalog.mcap.UnfinishedRecordingWarning")
def test_verify_works_on_an_unfinished_file(stepwise_file: Path, tmp_path: Path) -> None:
    data = stepwise_file.read_bytes()
    cut = tmp_path / "cut.mcap"
    # durable files are unchunked: cutting the tail leaves every earlier message readable
    cut.write_bytes(data[: len(data) * 2 // 3])
    r = verify_file(cut)
    assert r.ok and not r.finished and r.events > 100


def test_diff_of_a_file_and_its_replay(stepwise_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "d.mcap"
    replay_file(stepwise_file, out, overrides={"split_threshold": "0.9999"})
    d = diff_files(stepwise_file, out)
    assert d.splits_a and not d.splits_b
    assert d.first_choice_difference is None  # teacher-forced: same choices
    assert d.divergences_a == 0
    for fmt in ("csv", "markdown", "table"):
        proc = subprocess.run([*DALOG, "diff", str(stepwise_file), str(out), "--format", fmt],
                              capture_output=True, text=True, env=ENV)
        assert proc.returncode == 0, proc.stderr
        assert "split_turn" in proc.stdout and "final_p" in proc.stdout
    header = subprocess.run([*DALOG, "diff", str(stepwise_file), str(out), "-f", "csv"],
                            capture_output=True, text=True, env=ENV).stdout.splitlines()[0]
    assert header == "item,block,state,action,a,b"


def test_diff_refuses_recordings_of_different_inputs(stepwise_file: Path,
                                                     switching_file: Path) -> None:
    with pytest.raises(DalogError, match="same inputs"):
        diff_files(stepwise_file, switching_file)


def test_replay_with_another_learner_needs_confirmation(stepwise_file: Path,
                                                       tmp_path: Path) -> None:
    out = tmp_path / "x.mcap"
    with pytest.raises(ParameterError, match="--cross-learner"):
        replay_file(stepwise_file, out, learner="switching")
    assert not out.exists()
    s = replay_file(stepwise_file, out, learner="switching", cross_learner=True)
    assert s.learner == "switching"
    assert verify_file(out).ok  # a replay verifies teacher-forced, as it was made
    recorded = [e for e in read_events(stepwise_file) if isinstance(e, ev.Decision)]
    replayed = [e for e in read_events(out) if isinstance(e, ev.Decision)]
    assert [(d.motion, d.speech) for d in replayed] == [(d.motion, d.speech) for d in recorded]


@pytest.mark.parametrize("args, message", [
    (["--set", "alpah=0.2"], "alpha"),
    (["--set", "alpha=1.5"], "alpha"),
    (["--set", "tau"], "NAME=VALUE"),
    (["--learner", "switching"], "--cross-learner"),
    (["--learner", "nosuch", "--cross-learner"], "stepwise"),
])
def test_replay_bad_input_is_one_line_and_writes_nothing(
        stepwise_file: Path, tmp_path: Path, args: list[str], message: str) -> None:
    out = tmp_path / "o.mcap"
    proc = subprocess.run([*DALOG, "replay", str(stepwise_file), "-o", str(out), *args],
                          capture_output=True, text=True, env=ENV)
    assert proc.returncode != 0
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert message in proc.stderr and "Traceback" not in proc.stderr
    assert not out.exists()


def test_replay_refuses_its_input_as_output_and_a_file_without_session_start(
        stepwise_file: Path, tmp_path: Path) -> None:
    before = _sha(stepwise_file)
    with pytest.raises(OutputExistsError):
        replay_file(stepwise_file, stepwise_file, overwrite=True)
    assert _sha(stepwise_file) == before
    headless = tmp_path / "headless.mcap"
    write_recording(headless, [(m.event, m.log_time_ns) for m in read_messages(stepwise_file)
                               if not isinstance(m.event, ev.SessionStart)], mode="bulk")
    # the meaning check refuses it first (rule 'start'); read leniently, replay has no start
    with pytest.raises(ProtocolError, match=re.escape(RULES["start"])):
        replay_file(headless, tmp_path / "o.mcap")
    assert not (tmp_path / "o.mcap").exists()
    with lenient_reads(), pytest.warns(ProtocolViolationWarning), \
            pytest.raises(FileFormatError, match="session start"):
        replay_file(headless, tmp_path / "o.mcap")
    assert not (tmp_path / "o.mcap").exists()


def test_replay_reads_the_source_without_decoding_its_q_snapshots_and_summarises_the_same(
        stepwise_file: Path, tmp_path: Path) -> None:
    from dalog.mcap import Message, RawMessage, open_recording
    from dalog.replay.files import replay_stream, sha256_of

    raw = [m for m in open_recording(stepwise_file).messages_skipping(("/learner/q",))
           if isinstance(m, RawMessage)]
    assert raw and all(r.topic == "/learner/q" for r in raw)
    full = list(read_messages(stepwise_file))
    snaps = [m for m in full if isinstance(m.event, ev.QSnapshot)]
    assert [r.decode() for r in raw] == snaps
    assert all(isinstance(m, Message) for m in open_recording(stepwise_file)
               .messages_skipping(()))
    from_file = replay_file(stepwise_file, tmp_path / "r.mcap", overrides={"tau": "0.2"})
    _, from_stream = replay_stream([(m.event, m.log_time_ns) for m in full],
                                   source=str(stepwise_file),
                                   source_sha256=sha256_of(stepwise_file),
                                   overrides={"tau": "0.2"})
    assert from_file == from_stream


def _diff_reference(a: list[ev.Event], b: list[ev.Event]) -> tuple[object, ...]:
    """What a diff reports, computed the plain way: whole lists, one pass per item."""
    from dalog.learners import get
    from dalog.learners.params import params_of
    from dalog.world.protocol import kept_rewards

    def divergent(events: list[ev.Event]) -> list[int]:
        start = events[0]
        assert isinstance(start, ev.SessionStart)
        lrn = get(start.learner)
        params = params_of(lrn.params_type, dict(start.params))
        return [d.turn for d in events if isinstance(d, ev.Decision)
                and lrn.divergences(d, params)]

    def choices(d: ev.Decision) -> object:
        return {k: c.action for k, c in d.blocks.items()}, d.motion, d.speech

    da = [d for d in a if isinstance(d, ev.Decision)]
    db = [d for d in b if isinstance(d, ev.Decision)]
    first = next((x.turn for x, y in zip(da, db, strict=False) if choices(x) != choices(y)),
                 None)
    va, vb = divergent(a), divergent(b)
    splits = [tuple((e.turn, e.block, e.parent) for e in s if isinstance(e, ev.StateSplit))
              for s in (a, b)]
    return (sum(1 for _ in kept_rewards(a)), first, va[:1], vb[:1], len(va), len(vb),
            *splits)


@settings(max_examples=25, deadline=None)
@given(learner=st.sampled_from(["stepwise", "switching"]), seed=st.integers(0, 2**32),
       other=st.integers(0, 2**32), turns=st.integers(1, 40),
       alpha=st.sampled_from([None, "0.05", "0.5"]), changed=st.none() | st.integers(0, 80))
def test_diff_reads_each_side_once_and_reports_what_the_whole_lists_give(
        learner: str, seed: int, other: int, turns: int, alpha: str | None,
        changed: int | None) -> None:
    """diff_streams takes one-shot iterators (a recording read as a stream, never held
    whole) and reports the same kept turns, first choice difference, divergences and
    splits as the plain list computation, for a session and its replay under another
    seed or parameters (same inputs, other choices)."""
    from dalog.reduce.compare import diff_streams
    from dalog.replay.files import replay_stream

    from scripted import YesOnlyNodTeacher, run_closed_loop

    events, _ = run_closed_loop(learner, YesOnlyNodTeacher(), seed, turns)
    timed = [(e, 1_000 * i) for i, e in enumerate(events)]
    replayed, _ = replay_stream(timed, source="a.mcap", source_sha256="0" * 64,
                                seed=other, overrides={"alpha": alpha} if alpha else None)
    b = [e for e, _ in replayed]
    decisions = [i for i, e in enumerate(b) if isinstance(e, ev.Decision)]
    if changed is not None and changed < len(decisions):
        i = decisions[changed]
        motion = "shake" if b[i].motion != "shake" else "nod"  # type: ignore[attr-defined]
        b[i] = msgspec.structs.replace(b[i], motion=motion)
    d = diff_streams(iter(events), iter(b))
    got = (d.turns, d.first_choice_difference,
           [d.first_divergence_a] if d.first_divergence_a is not None else [],
           [d.first_divergence_b] if d.first_divergence_b is not None else [],
           d.divergences_a, d.divergences_b, d.splits_a, d.splits_b)
    assert got == _diff_reference(events, b)
    assert d.turns == turns
