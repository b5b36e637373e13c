"""The vectorized batch reducer equals the scalar teacher-forced reducer, set by set."""

from __future__ import annotations

import math
import pickle
from typing import Any

import msgspec
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dalog.errors import ParameterError, ProtocolError
from dalog.events import (
    Correction,
    Decision,
    Event,
    Perception,
    PolicyChange,
    QSnapshot,
    Reward,
    SessionEnd,
    StateSplit,
    Utterance,
)
from dalog.learners import make_start
from dalog.learners.batch import (
    BatchResult,
    ParamSets,
    compile_recording,
    reduce_batch,
    run,
)
from dalog.mcap import read_events
from dalog.reduce.fold import derive, derive_with_report
from dalog.replication.simulate import events_of, simulate
from dalog.world import default_world, label

from sessions import record_session

TOL = 1e-12
WORLD = default_world()

# Each grid holds the recorded parameters (the defaults), so one set never diverges.
STEPWISE_GRID: dict[str, list[Any]] = {
    "alpha": [0.05, 0.1, 0.3], "tau": [0.08, 0.16, 0.32], "split_threshold": [0.6, 0.8, 0.95],
    "split_init": ["copy", "zero"], "consistency": ["sample", "greedy"],
    "memory_update": ["target", "both"]}
SWITCHING_GRID: dict[str, list[Any]] = {
    "alpha": [0.05, 0.1, 0.3], "tau": [0.08, 0.16, 0.32], "q_init": [0.0, -0.4],
    "recall_threshold": [0.3, 1 / 3, 0.4, 0.45],  # 1/3: an untouched memory row, exactly
    "memory_update": ["always", "memorize_only"]}


def assert_matches_scalar(events: list[Event], ps: ParamSets, res: BatchResult,
                          seed: int | list[int] | None = None) -> None:
    """Every derived number of every parameter set equals the scalar forced reduction's."""
    h = res.history
    assert h is not None
    assert res.size == ps.size
    for j in range(ps.size):
        s = seed[j] if isinstance(seed, list) else seed
        out, rep = derive_with_report(events, params=ps.row(j), forced=True, seed=s)
        decisions = [e for e in out if isinstance(e, Decision)]
        assert [(d.turn, d.attempt) for d in decisions] == list(
            zip(res.decision_turn.tolist(), res.decision_attempt.tolist(), strict=True))
        for d, dec in enumerate(decisions):
            for block, bc in dec.blocks.items():
                assert bc.state == res.states[block][h.decision_state[block][j, d]]
                probs = h.decision_probabilities[block][j, d]
                for a, pa in zip(res.actions[block], probs, strict=True):
                    assert abs(bc.probabilities[a] - pa) <= TOL, (j, d, block, a)
            if res.learner == "switching":
                if dec.recall_probability is None:
                    assert math.isnan(res.recall_probability[j, d])
                else:
                    assert abs(dec.recall_probability - res.recall_probability[j, d]) <= TOL
                    assert dec.verified == bool(res.verified[j, d])
        k = -1
        last: dict[str, QSnapshot] = {}
        for e in out:
            if isinstance(e, Reward):
                k += 1
            elif isinstance(e, QSnapshot):
                last[e.block] = e
                keys = res.states[e.block]
                shown = {keys[r] for r in np.flatnonzero(h.visible_after[e.block][j, k])}
                assert shown == set(e.states), (j, k, e.block)
                for state, acts in e.states.items():
                    r = keys.index(state)
                    for ai, a in enumerate(res.actions[e.block]):
                        assert abs(acts[a].q - h.q_after[e.block][j, k, r, ai]) <= TOL
                        assert abs(acts[a].p - h.p_after[e.block][j, k, r, ai]) <= TOL
        assert k + 1 == len(res.reward_turn)
        for block, snap in last.items():
            keys = res.states[block]
            assert {keys[r] for r in np.flatnonzero(res.visible[block][j])} == set(snap.states)
            for state, acts in snap.states.items():
                for ai, a in enumerate(res.actions[block]):
                    assert abs(acts[a].q - res.q[block][j, keys.index(state), ai]) <= TOL
                    assert abs(acts[a].p - res.p[block][j, keys.index(state), ai]) <= TOL
        splits = [e for e in out if isinstance(e, StateSplit)]
        assert [(e.turn, e.block, e.parent) for e in splits] == res.splits(j)
        for e in splits:
            b, i = res.split_blocks.index(e.block), res.particles.index(e.parent)
            assert abs(e.probability - res.split_probability[j, b, i]) <= TOL
        policy = [e.turn for e in out if isinstance(e, PolicyChange)]
        assert len(policy) <= 1
        assert (policy[0] if policy else -1) == res.policy_turn[j]
        assert [(d.turn, d.attempt, d.blocks) for d in rep.divergences] == res.divergences(j)
        assert rep.count == res.divergence_count()[j]
        assert (-1 if rep.first_turn is None else rep.first_turn) == \
            res.first_divergence_turn()[j]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[Event]]:
    d = tmp_path_factory.mktemp("batch")
    return {lrn: list(read_events(record_session(d / f"{lrn}.mcap", learner=lrn, turns=70)))
            for lrn in ("stepwise", "switching")}


def test_batch_equals_scalar_for_every_parameter_set_of_a_recorded_stepwise_session(
        recorded: dict[str, list[Event]]) -> None:
    events = recorded["stepwise"]
    ps = ParamSets.from_grid("stepwise", events[0].params, STEPWISE_GRID)  # type: ignore[attr-defined]
    res = reduce_batch(events, ps, history=True)
    # the session exercises what must agree: corrections, splits, the policy change, and
    # parameter sets that split differently or never
    assert any(isinstance(e, Correction) for e in events)
    assert (res.policy_turn > 0).any()
    assert len({tuple(res.splits(j)) for j in range(ps.size)}) > 3
    assert (res.divergence_count() == 0).any() and (res.divergence_count() > 0).any()
    assert_matches_scalar(events, ps, res)


def test_batch_equals_scalar_for_every_parameter_set_of_a_recorded_switching_session(
        recorded: dict[str, list[Event]]) -> None:
    events = recorded["switching"]
    ps = ParamSets.from_grid("switching", events[0].params, SWITCHING_GRID)  # type: ignore[attr-defined]
    res = reduce_batch(events, ps, history=True)
    assert np.isfinite(res.recall_probability).any()
    assert res.verified.any() and not res.verified[np.isfinite(res.recall_probability)].all()
    assert_matches_scalar(events, ps, res)


@pytest.mark.parametrize(("persona", "learner"), [
    ("tightening", "stepwise"), ("patient", "stepwise"), ("staged", "switching")])
def test_batch_equals_scalar_on_simulated_sessions(persona: str, learner: str) -> None:
    events = events_of(simulate(persona, learner, seed=3))
    rng = np.random.default_rng(7)
    rows: list[dict[str, Any]] = []
    for _ in range(6):
        r: dict[str, Any] = {"alpha": rng.uniform(0.02, 0.5), "tau": rng.uniform(0.05, 0.5)}
        if learner == "stepwise":
            r["split_threshold"] = rng.uniform(0.4, 0.95)
            r["split_init"] = rng.choice(["copy", "zero"])
        else:
            r["recall_threshold"] = rng.uniform(0.2, 0.6)
        rows.append(r)
    ps = ParamSets.from_dicts(learner, rows)
    assert_matches_scalar(events, ps, reduce_batch(events, ps, history=True))


def test_recall_verifies_only_strictly_above_the_threshold() -> None:
    """On an untouched memory row P(word | object) is exactly 1/3 (three words)."""
    start = make_start("switching", None, 1, None, "t")
    inputs: list[Event] = [start, Perception(seq=0, turn=1, object="apple", source="simulated"),
                           Utterance(seq=0, turn=1, text="ringo da ka", word="apple",
                                     particle="ka", label="yes"),
                           Reward(seq=0, turn=1, value=1, judged_turn=1)]
    events = list(derive(inputs))
    k, d = next((k, e) for k, e in enumerate(events) if isinstance(e, Decision))
    bc = d.blocks["process"]
    events[k] = msgspec.structs.replace(  # the recording recalled on turn 1
        d, blocks=d.blocks | {"process": msgspec.structs.replace(bc, action="recall")})
    ps = ParamSets.from_dicts("switching", [{"recall_threshold": 1 / 3},
                                            {"recall_threshold": 0.3333}])
    res = reduce_batch(events, ps, history=True)
    assert res.recall_probability[0, 0] == 1 / 3
    assert res.verified[:, 0].tolist() == [False, True]
    assert_matches_scalar(events, ps, res)


def test_a_seed_override_gives_the_scalar_draws_of_that_seed_per_parameter_set(
        recorded: dict[str, list[Event]]) -> None:
    events = recorded["stepwise"]
    ps = ParamSets.from_dicts("stepwise", [{"alpha": 0.2}, {"split_threshold": 0.5},
                                           {"tau": 0.3}])
    same = reduce_batch(events, ps, seed=99, history=True)
    assert_matches_scalar(events, ps, same, seed=99)
    per_set = reduce_batch(events, ps, seed=[5, 6, 7], history=True)
    assert_matches_scalar(events, ps, per_set, seed=[5, 6, 7])
    recorded_seed = reduce_batch(events, ps)
    assert not np.array_equal(same.divergence_bits, recorded_seed.divergence_bits)


# --------------------------------------------------------------------------- random streams

SETTINGS = settings(max_examples=100, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


@st.composite
def param_rows(draw: st.DrawFn, learner: str) -> list[dict[str, Any]]:
    """1-4 parameter sets; small split thresholds now and then so that splits happen."""
    rows = []
    for _ in range(draw(st.integers(1, 4))):
        p: dict[str, Any] = {"alpha": draw(st.floats(0.01, 1.0)),
                             "tau": draw(st.floats(0.02, 2.0)),
                             "q_init": draw(st.sampled_from([0.0, -0.5, 0.3]))}
        if learner == "switching":
            p["recall_threshold"] = draw(st.floats(0.05, 0.95))
            p["memory_update"] = draw(st.sampled_from(["always", "memorize_only"]))
        else:
            p["split_threshold"] = draw(st.sampled_from([0.8, 0.3, 0.45, 0.6, 0.95]))
            p["split_init"] = draw(st.sampled_from(["copy", "zero"]))
            p["consistency"] = draw(st.sampled_from(["sample", "greedy"]))
            p["memory_update"] = draw(st.sampled_from(["target", "both"]))
        rows.append(p)
    return rows


@st.composite
def recordings(draw: st.DrawFn) -> tuple[list[Event], list[dict[str, Any]]]:
    """A random valid session (random inputs, corrections, rewards; sometimes an end or an
    unrewarded last turn) recorded unforced under random parameters, and parameter sets."""
    learner = draw(st.sampled_from(["switching", "stepwise"]))
    seed = draw(st.integers(0, 2**53 - 1))
    rec_params = draw(param_rows(learner))[0]
    events: list[Event] = [make_start(learner, rec_params, seed, None, "hyp")]
    objects, words, particles = WORLD.objects, WORLD.words, WORLD.particles
    n = draw(st.integers(0, 40))
    for t in range(1, n + 1):
        obj = draw(st.sampled_from(objects))
        events.append(Perception(seq=0, turn=t, object=obj, source="simulated"))
        if draw(st.integers(0, 14)) == 0:
            obj = draw(st.sampled_from(objects))
            events.append(Correction(seq=0, turn=t, target="perception", object=obj))
        word, particle = draw(st.sampled_from(words)), draw(st.sampled_from(particles))
        events.append(Utterance(seq=0, turn=t, text=f"{word} da {particle}", word=word,
                                particle=particle, label=label(WORLD, obj, word)))
        for _ in range(draw(st.integers(0, 9)) // 8):
            if draw(st.booleans()):
                obj = draw(st.sampled_from(objects))
                events.append(Correction(seq=0, turn=t, target="perception", object=obj,
                                         label=label(WORLD, obj, word)))
            else:
                word, particle = draw(st.sampled_from(words)), draw(st.sampled_from(particles))
                events.append(Correction(seq=0, turn=t, target="utterance",
                                         text=f"{word} da {particle}", word=word,
                                         particle=particle, label=label(WORLD, obj, word)))
        if t < n or draw(st.integers(0, 4)) > 0:  # the last turn may stay unrewarded
            events.append(Reward(seq=0, turn=t, value=draw(st.sampled_from([1, -1])),
                                 judged_turn=t))
        elif draw(st.booleans()):
            break
    else:
        if draw(st.booleans()):
            events.append(SessionEnd(seq=0, turn=n, reason="completed", turns=n))
    return list(derive(events)), draw(param_rows(learner))


@SETTINGS
@given(recordings(), st.sampled_from([None, None, 12345]))
def test_batch_equals_scalar_on_random_streams_and_parameter_sets(
        rec: tuple[list[Event], list[dict[str, Any]]], seed: int | None) -> None:
    events, rows = rec
    learner = events[0].learner  # type: ignore[attr-defined]
    ps = ParamSets.from_dicts(learner, rows)
    assert_matches_scalar(events, ps, reduce_batch(events, ps, seed=seed, history=True),
                          seed=seed)


# --------------------------------------------------------------------------- purity


def _arrays(res: BatchResult) -> dict[str, Any]:
    return {k: getattr(res, k) for k in ("divergence_bits", "split_turn", "policy_turn",
                                         "criterion_turn", "recall_probability")} | {
        f"q_{b}": v for b, v in res.q.items()} | {f"p_{b}": v for b, v in res.p.items()}


def test_batch_is_a_pure_function_of_picklable_inputs_and_outputs(
        recorded: dict[str, list[Event]]) -> None:
    events = recorded["stepwise"]
    prog = compile_recording(events)
    ps = ParamSets.from_grid("stepwise", prog.params, {"alpha": [0.1, 0.2], "tau": [0.1]})
    before = {k: v.copy() for k, v in ps.values.items()}
    prog2, ps2 = pickle.loads(pickle.dumps((prog, ps)))
    a, b = run(prog, ps), run(prog2, ps2)
    b2 = pickle.loads(pickle.dumps(b))
    for k, v in _arrays(a).items():
        np.testing.assert_array_equal(v, _arrays(b2)[k], err_msg=k)
    assert all(np.array_equal(before[k], ps.values[k]) for k in before)  # inputs untouched
    assert pickle.dumps(compile_recording(events)) == pickle.dumps(prog)  # deterministic


def test_chunks_of_parameter_sets_give_the_same_results_as_one_run(
        recorded: dict[str, list[Event]]) -> None:
    prog = compile_recording(recorded["stepwise"])
    ps = ParamSets.from_grid("stepwise", prog.params, {
        "alpha": list(np.linspace(0.05, 0.3, 5)), "split_threshold": [0.6, 0.7, 0.8, 0.9]})
    whole = run(prog, ps)
    parts = [run(prog, ps.slice(s, s + 7)) for s in range(0, ps.size, 7)]
    for k, v in _arrays(whole).items():
        np.testing.assert_array_equal(v, np.concatenate([_arrays(p)[k] for p in parts]), k)


# --------------------------------------------------------------------------- criterion


def _direct_criterion(events: list[Event], params: dict[str, Any], block: str,
                      particle: str, correct: dict[str, str], needs_split: bool,
                      threshold: float = 0.9) -> int:
    """Turns to criterion straight from the scalar QSnapshots (the definition)."""
    out = list(derive(events, params=params, forced=True))
    split_turn = next((e.turn for e in out if isinstance(e, StateSplit)
                       and e.block == block and e.parent == particle), None)
    ok_turns: list[tuple[int, bool]] = []
    for e in out:
        if isinstance(e, QSnapshot) and e.block == block:
            split = split_turn is not None and e.turn >= split_turn
            states = [f"{particle}_yes", f"{particle}_no"] if split else [particle]
            ok = (split or not needs_split) and all(
                e.states[s][correct[s]].p > threshold for s in states)
            ok_turns.append((e.turn, ok))
    crit = -1
    for t, ok in ok_turns:
        if not ok:
            crit = -1
        elif crit < 0:
            crit = t
    return crit


def test_turns_to_criterion_matches_a_direct_computation_from_scalar_snapshots() -> None:
    events = events_of(simulate("tightening", "stepwise", seed=3, turns=150))
    ps = ParamSets.from_grid("stepwise", {}, {"alpha": [0.1, 0.3], "tau": [0.08, 0.16],
                                              "split_threshold": [0.6, 0.9]})
    res = reduce_batch(events, ps)
    motion = {"yo": "nod", "ne": "nod", "ka": "nod", "yo_yes": "nod", "ne_yes": "nod",
              "ka_yes": "nod", "yo_no": "shake", "ne_no": "shake", "ka_no": "shake"}
    speech = {"ne": "nee", "ne_yes": "nee"}
    speech |= {s: "none" for s in motion if s not in speech}
    found = 0
    for j in range(ps.size):
        for b, block in enumerate(res.criterion_blocks):
            for i, particle in enumerate(res.particles):
                want = _direct_criterion(events, ps.row(j), block, particle,
                                         motion if block == "motion" else speech,
                                         block == "motion" and particle == "ka")
                assert res.criterion_turn[j, b, i] == want, (j, block, particle)
                found += want > 0
    assert found > 0  # some criteria are met, so the comparison is not all -1


# --------------------------------------------------------------------------- errors


def test_parameter_sets_are_validated_like_the_scalar_learner() -> None:
    with pytest.raises(ParameterError, match=r"'alpha' = 1\.5 is out of range"):
        ParamSets.from_dicts("stepwise", [{"alpha": 0.1}, {"alpha": 1.5}])
    good = ParamSets.from_dicts("stepwise", [{}])
    bad = dict(good.values) | {"split_init": np.array(["half"])}
    with pytest.raises(ParameterError, match="'split_init' = 'half' is not an option"):
        ParamSets("stepwise", bad)
    with pytest.raises(ParameterError, match="unknown parameter 'recall_threshold'"):
        ParamSets("stepwise", dict(good.values) | {"recall_threshold": np.array([0.4])})


def _without_decisions(events: list[Event]) -> list[Event]:
    return [e for e in events if not isinstance(e, Decision)]


def _other_input_decision(events: list[Event]) -> list[Event]:
    out = list(events)
    i = next(k for k, e in enumerate(out) if isinstance(e, Decision))
    d = out[i]
    assert isinstance(d, Decision)
    out[i] = msgspec.structs.replace(d, word="tasty" if d.word != "tasty" else "apple")
    return out


def _reward_before_decision(events: list[Event]) -> list[Event]:
    i = next(k for k, e in enumerate(events) if isinstance(e, Utterance))
    return [*events[:i], Reward(seq=events[i].seq, turn=events[i].turn, value=1,
                                judged_turn=events[i].turn)]


@pytest.mark.parametrize("spoil", [_without_decisions, _other_input_decision,
                                   _reward_before_decision])
def test_compile_raises_the_error_of_the_scalar_forced_reduction(
        recorded: dict[str, list[Event]], spoil: Any) -> None:
    events = spoil(recorded["stepwise"])
    with pytest.raises(ProtocolError) as scalar:
        list(derive(events, forced=True))
    with pytest.raises(ProtocolError) as batch:
        compile_recording(events)
    assert str(batch.value) == str(scalar.value)


def test_a_recorded_decision_without_its_hidden_choice_is_refused(
        recorded: dict[str, list[Event]]) -> None:
    events = list(recorded["switching"])
    i = next(k for k, e in enumerate(events) if isinstance(e, Decision))
    d = events[i]
    assert isinstance(d, Decision)
    events[i] = msgspec.structs.replace(d, blocks={"speech": d.blocks["speech"]})
    with pytest.raises(ProtocolError, match="shows no process"):
        compile_recording(events)


# --------------------------------------------------------------------------- undo


def _with_undone_rewards(events: list[Event], turns: set[int]) -> list[Event]:
    """``events`` with, before the Reward of each turn in ``turns``, a mis-keyed Reward of
    the other sign that an Undo takes back (renumbered: seq in write order)."""
    from dalog.events import Undo

    out: list[Event] = []
    for e in events:
        if isinstance(e, Reward) and e.turn in turns:
            wrong = Reward(seq=0, turn=e.turn, value=-e.value, judged_turn=e.turn)  # type: ignore[arg-type]
            out += [wrong, Undo(seq=0, turn=e.turn, undone_seq=0)]
        out.append(e)
    renumbered: list[Event] = []
    last_reward = 0
    for i, e in enumerate(out):
        e = msgspec.structs.replace(e, seq=i)
        if isinstance(e, Reward):
            last_reward = i
        elif type(e).__name__ == "Undo":
            e = msgspec.structs.replace(e, undone_seq=last_reward)
        renumbered.append(e)
    return renumbered


def test_an_undone_reward_does_not_count(recorded: dict[str, list[Event]]) -> None:
    """Hand-made stream (until the scalar learners read Undo): the mis-keyed rewards an
    Undo takes back leave every outcome as in the stream without them."""
    for learner, grid in (("stepwise", STEPWISE_GRID), ("switching", SWITCHING_GRID)):
        events = recorded[learner]
        turns = {3, 10, 11, 40}
        undone = _with_undone_rewards(events, turns)
        assert sum(type(e).__name__ == "Undo" for e in undone) == len(turns)
        ps = ParamSets.from_grid(learner, events[0].params, grid)  # type: ignore[attr-defined]
        a, b = compile_recording(events), compile_recording(undone)
        assert a.ops == b.ops and np.array_equal(a.reward_value, b.reward_value)
        ra, rb = run(a, ps), run(b, ps)
        for k, v in _arrays(ra).items():
            np.testing.assert_array_equal(v, _arrays(rb)[k], err_msg=k)


def test_an_undo_that_is_not_of_the_last_reward_is_a_protocol_error(
        recorded: dict[str, list[Event]]) -> None:
    from dalog.events import Undo

    events = _with_undone_rewards(recorded["stepwise"], {5})
    i = next(k for k, e in enumerate(events) if isinstance(e, Undo))
    undo = events[i]
    assert isinstance(undo, Undo)
    bad = [*events[:i], msgspec.structs.replace(undo, undone_seq=undo.undone_seq - 1),
           *events[i + 1:]]
    with pytest.raises(ProtocolError, match="not the reward of the last turn"):
        compile_recording(bad)
    twice = [*events[:i + 1], msgspec.structs.replace(undo, seq=undo.seq + 1),
             *events[i + 1:]]
    with pytest.raises(ProtocolError, match="not the reward of the last turn"):
        compile_recording(twice)
