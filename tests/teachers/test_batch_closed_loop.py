"""The batch closed loop equals the scalar `dalog simulate`, session by session."""

from __future__ import annotations

from typing import Any

import msgspec
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dalog import analysis as an
from dalog.events import Decision, PolicyChange, QSnapshot, Reward, StateSplit
from dalog.replication.simulate import simulate
from dalog.tables.export import tables
from dalog.teachers import batch as batch_mod
from dalog.teachers import judge, load_persona, participant_names, schedule
from dalog.teachers._tightening import BatchJudge, judge_batch
from dalog.teachers.batch import ClosedLoopResult, ParamSets, grid, simulate_batch
from dalog.teachers.rules import MOTIONS, SPEECHES
from dalog.world import default_world

WORLD = default_world()
HIDDEN = {"switching": ("process", ("memorize", "recall")),
          "stepwise": ("belief", ("yes", "no"))}


def _param_sets(learner: str) -> st.SearchStrategy[dict[str, Any]]:
    common = {"alpha": st.floats(0.02, 0.6), "tau": st.floats(0.05, 0.5),
              "q_init": st.floats(-0.5, 0.5)}
    if learner == "switching":
        extra = {"recall_threshold": st.floats(0.05, 0.95),
                 "memory_update": st.sampled_from(["always", "memorize_only"])}
    else:
        extra = {"split_threshold": st.floats(0.3, 0.95),
                 "split_init": st.sampled_from(["copy", "zero"]),
                 "consistency": st.sampled_from(["sample", "greedy"]),
                 "memory_update": st.sampled_from(["target", "both"])}
    return st.fixed_dictionaries({**common, **extra})


def assert_session_equals_scalar(res: ClosedLoopResult, j: int, s: int,
                                 params: dict[str, Any]) -> None:
    """Decisions (hidden choice, motion, speech), rewards, splits, the policy change and
    the final Q of session (j, s) equal the scalar simulate's."""
    learner, persona = res.learner, res.persona
    stream = [e for e, _ in simulate(persona, learner, params=params, seed=int(res.seeds[s]))]
    last = {}
    for e in stream:
        if isinstance(e, Decision):
            last[e.turn] = e
    decisions = [last[t] for t in sorted(last)]
    arr = res.arrays
    assert [MOTIONS[i] for i in arr["trace_motion"][j, s]] == [d.motion for d in decisions]
    assert [SPEECHES[i] for i in arr["trace_speech"][j, s]] == [d.speech for d in decisions]
    name, options = HIDDEN[learner]
    hidden = [d.blocks["process"].action if learner == "switching" else d.belief
              for d in decisions]
    assert [options[i] for i in arr[f"trace_{name}"][j, s]] == hidden
    assert list(arr["trace_reward"][j, s]) == [e.value for e in stream if isinstance(e, Reward)]
    snaps = {e.block: e for e in stream if isinstance(e, QSnapshot)}
    for block, snap in snaps.items():
        q = arr[f"q_{block}"][j, s]
        rows, acts = res.rows(block), res.actions(block)
        for key, values in snap.states.items():
            for action, av in values.items():
                assert abs(q[rows.index(key), acts.index(action)] - av.q) <= 1e-12
    if learner == "stepwise":
        splits = {(e.block, e.parent): e.turn for e in stream if isinstance(e, StateSplit)}
        for b, block in enumerate(("motion", "speech")):
            for i, p in enumerate(WORLD.particles):
                assert arr["split_turn"][j, s, b, i] == splits.get((block, p), -1)
        policy = [e.turn for e in stream if isinstance(e, PolicyChange)]
        assert arr["policy_turn"][j, s] == (policy[0] if policy else -1)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_batch_equals_scalar_on_hypothesis_chosen_personas_seeds_and_parameters(
        data: st.DataObject) -> None:
    name = data.draw(st.sampled_from(participant_names()))
    persona = load_persona(name)
    learner = "switching" if persona.experiment == 1 else "stepwise"
    if persona.turns > 110:
        persona = load_persona(name, {"turns": 110})
    seeds = data.draw(st.lists(st.integers(0, 2**53 - 1), min_size=1, max_size=3,
                               unique=True))
    rows = data.draw(st.lists(_param_sets(learner), min_size=1, max_size=2))
    res = simulate_batch(persona, learner, ParamSets.from_dicts(learner, rows), seeds,
                         trace=True)
    full = ParamSets.from_dicts(learner, rows)
    for j in range(full.size):
        for s in range(len(seeds)):
            assert_session_equals_scalar(res, j, s, full.row(j))


@pytest.mark.parametrize(("name", "learner"), [("S1", "stepwise"), ("P2", "switching"),
                                               ("P2", "stepwise"), ("S12", "switching")])
def test_defaults_and_other_learners_equal_scalar(name: str, learner: str) -> None:
    res = simulate_batch(load_persona(name), learner, seeds=np.arange(6), trace=True)
    for s in range(6):
        assert_session_equals_scalar(res, 0, s, {})


def test_reward_noise_equals_scalar() -> None:
    persona = load_persona("S9", {"reward_noise": 0.2})
    res = simulate_batch(persona, seeds=[3, 4], trace=True)
    for s in range(2):
        assert_session_equals_scalar(res, 0, s, {})


def test_checkpoints_and_criteria_equal_the_scalar_stream() -> None:
    """Q after turn 68 equals the scalar QSnapshot of turn 68; turns to criterion equal
    dalog.analysis.turns_to_criterion on the scalar recording."""
    persona = load_persona("S1", {"turns": 200})  # long enough to reach the ka criterion
    res = simulate_batch(persona, seeds=[5, 6, 7], checkpoints=(68,), criteria=True)
    assert (res.arrays["criterion"][0, :, 0, 2] > 0).all()
    for s, seed in enumerate((5, 6, 7)):
        stream = simulate(persona, "stepwise", seed=seed)
        at68 = {e.block: e for e, _ in stream if isinstance(e, QSnapshot) and e.turn == 68}
        q = res.arrays["q_motion@68"][0, s]
        for key, values in at68["motion"].states.items():
            assert abs(q[res.rows("motion").index(key), 0] - values["nod"].q) <= 1e-12
        crit = an.turns_to_criterion(tables(stream, file="x"))
        turn = {(r["block"], r["state"]): r["criterion_turn"] for r in crit.iter_rows(named=True)}
        children = [turn.get(("motion", k)) for k in ("ka_yes", "ka_no")]
        want = max(children) if all(c is not None for c in children) else -1  # type: ignore[type-var]
        assert res.arrays["criterion"][0, s, 0, 2] == want  # motion ka needs both children
        for b, block in enumerate(("motion", "speech")):
            for i, p in enumerate(WORLD.particles):
                if res.split(block, p)[0, s] or (block, p) == ("motion", "ka"):
                    continue
                got = res.arrays["criterion"][0, s, b, i]
                expected = turn.get((block, p))
                assert got == (-1 if expected is None else expected), (block, p)


def test_results_do_not_depend_on_chunking(monkeypatch: pytest.MonkeyPatch) -> None:
    persona = load_persona("P4")
    ps = grid("switching", {"recall_threshold": [0.2, 0.4, 0.6]})
    whole = simulate_batch(persona, params=ps, seeds=np.arange(10), criteria=True)
    monkeypatch.setattr(batch_mod, "CHUNK_CELLS", 27 * 3)
    monkeypatch.setattr(batch_mod, "CHUNK_SESSIONS", 4)
    batch_mod._draws.cache_clear()
    batch_mod._schedule.cache_clear()
    parts = simulate_batch(persona, params=ps, seeds=np.arange(10), criteria=True)
    for k, v in whole.arrays.items():
        assert np.array_equal(v, parts.arrays[k]), k


def test_schedule_rows_are_the_single_seed_schedules() -> None:
    persona = load_persona("P9")
    many = schedule(persona, WORLD, [3, 9, 2**50])
    for row, seed in enumerate((3, 9, 2**50)):
        one = schedule(persona, WORLD, [seed])
        for field in ("particle", "no", "object", "word"):
            assert np.array_equal(getattr(many, field)[row], getattr(one, field)[0])


@settings(max_examples=40, deadline=None)
@given(responses=st.lists(st.tuples(st.sampled_from(["yes", "no"]),
                                    st.sampled_from(WORLD.particles),
                                    st.sampled_from(MOTIONS), st.sampled_from(SPEECHES)),
                          max_size=40),
       name=st.sampled_from(["S1", "S3", "S7", "S8", "P5"]))
def test_batch_judge_equals_the_scalar_judge(responses: list[tuple[str, str, str, str]],
                                             name: str) -> None:
    persona = load_persona(name)
    bj = BatchJudge.of(persona, WORLD)
    state = (0,) * len(persona.tightenings)
    counts = np.zeros((bj.size, 1), dtype=np.int64)
    for lab, p, m, sp in responses:
        value, state, _ = judge(persona, state, lab, p, m, sp)
        got, _ = judge_batch(bj, counts, np.asarray([lab == "no"]),
                             np.asarray([WORLD.particles.index(p)]),
                             np.asarray([MOTIONS.index(m)]), np.asarray([SPEECHES.index(sp)]))
        assert got[0] == value
        assert tuple(counts[:, 0]) == state


def test_param_arrays_validate_like_the_scalar_learner() -> None:
    from dalog.errors import ParameterError

    with pytest.raises(ParameterError, match="split_threshold"):
        ParamSets.from_dicts("stepwise", [{"split_threshold": 1.5}])
    with pytest.raises(ParameterError, match="unknown parameter 'recall_threshold'"):
        ParamSets("stepwise", {**ParamSets.from_dicts("stepwise", [{}]).values,
                                 "recall_threshold": np.asarray([0.4])})
    sets = grid("switching", {"q_init": [0.0, 0.1], "recall_threshold": [0.3, 0.5]})
    assert [sets.row(j)["recall_threshold"] for j in range(4)] == [0.3, 0.5, 0.3, 0.5]
    assert msgspec.structs.asdict(load_persona("S1"))["name"] == "S1"
