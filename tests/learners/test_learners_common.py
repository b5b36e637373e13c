"""Eqs. (1)/(2), sampling, parameters, registry and the SessionStart helper."""

from __future__ import annotations

import math

import pytest

import dalog
from dalog.errors import ParameterError
from dalog.events import Decision, QSnapshot
from dalog.learners import (
    StepwiseParams,
    SwitchingParams,
    get,
    make_start,
    names,
    params_from_mapping,
    parse_set,
    to_dict,
)
from dalog.learners.base import argmax, sample, softmax, update
from dalog.world import default_world

from scripted import perception, reward, start, utterance

# ---------------------------------------------------------------- eq. (1) and eq. (2)


def test_eq1_update_by_hand() -> None:
    """Q <- Q + alpha (r - Q), alpha 0.1: 0 -> 0.1 after +1, then 0.1 -> -0.01 after -1."""
    assert update(0.0, 1.0, 0.1) == pytest.approx(0.1, abs=1e-15)
    assert update(0.1, -1.0, 0.1) == pytest.approx(0.1 + 0.1 * (-1.0 - 0.1), abs=1e-15)
    assert update(0.1, -1.0, 0.1) == pytest.approx(-0.01, abs=1e-15)


def test_eq2_softmax_by_hand() -> None:
    """softmax([0.1, 0]) at tau 0.16 = e^0.625 / (e^0.625 + 1) = 0.65135486..."""
    p = softmax((0.1, 0.0), 0.16)
    by_hand = math.exp(0.625) / (math.exp(0.625) + 1.0)
    assert p[0] == pytest.approx(by_hand, rel=1e-14)
    assert p[0] == pytest.approx(0.6513548646660542, rel=1e-14)
    assert p[1] == pytest.approx(1.0 / (math.exp(0.625) + 1.0), rel=1e-14)
    assert all(type(x) is float for x in p)


def test_eq2_softmax_is_stable_for_large_values() -> None:
    """The max is subtracted: Q/tau far beyond exp's range still gives probabilities."""
    p = softmax((1000.0, 0.0, -1000.0), 0.01)
    assert p == (1.0, 0.0, 0.0)
    assert softmax((5.0, 5.0), 1e-6) == (0.5, 0.5)


def test_eqs_1_and_2_inside_the_learner() -> None:
    """After one +1 the chosen speech action has Q 0.1 and p = e^0.625/(e^0.625+1)."""
    lrn = get("switching")
    state = lrn.init(start("switching", seed=5))
    state, _ = lrn.step(state, perception(1, "apple", 1))
    state, (d,) = lrn.step(state, utterance(1, "apple", "apple", "yo", 2))
    assert isinstance(d, Decision)
    state, snaps = lrn.step(state, reward(1, 1, 4))
    speech = next(s for s in snaps if isinstance(s, QSnapshot) and s.block == "speech")
    row = speech.states["yo"]
    assert row[d.speech].q == pytest.approx(0.1, abs=1e-15)
    assert row[d.speech].p == pytest.approx(math.exp(0.625) / (math.exp(0.625) + 1), rel=1e-14)


def test_sampling_takes_first_action_whose_cumulative_probability_exceeds_draw() -> None:
    p = (0.25, 0.25, 0.5)
    assert sample(p, 0.0) == 0
    assert sample(p, 0.2499) == 0
    assert sample(p, 0.25) == 1  # cumulative 0.25 does not exceed 0.25
    assert sample(p, 0.4999) == 1
    assert sample(p, 0.5) == 2
    assert sample(p, 0.9999999) == 2
    # rounding leaves the sum below the draw: the last action with p > 0
    assert sample((0.5, 0.4999999, 0.0), 0.99999999) == 1
    assert sample((0.2, 0.2, 0.2), 0.9) == 2  # the last action itself when it has p > 0
    assert sample((0.0, 0.0), 0.5) == 1  # no action with p > 0: the last one


def test_argmax_breaks_ties_to_the_first_action() -> None:
    assert argmax((0.5, 0.5)) == 0
    assert argmax((0.2, 0.4, 0.4)) == 1


# ---------------------------------------------------------------- parameters


def test_params_defaults_are_model_md() -> None:
    assert to_dict(SwitchingParams()) == {
        "alpha": 0.1, "tau": 0.16, "q_init": 0.0, "recall_threshold": 0.4,
        "memory_update": "always"}
    assert StepwiseParams().to_dict() == {
        "alpha": 0.1, "tau": 0.16, "q_init": 0.0, "split_threshold": 0.8,
        "split_init": "copy", "consistency": "sample", "memory_update": "target"}


@pytest.mark.parametrize(("learner", "name", "value", "expect"), [
    ("switching", "alpha", 0.0, "(0, 1]"),
    ("switching", "alpha", 1.5, "(0, 1]"),
    ("stepwise", "alpha", -0.1, "(0, 1]"),
    ("switching", "tau", 0.0, "(0, inf)"),
    ("stepwise", "tau", -1.0, "(0, inf)"),
    ("stepwise", "tau", math.inf, "(0, inf)"),
    ("switching", "q_init", math.nan, "finite"),
    ("switching", "recall_threshold", 0.0, "(0, 1)"),
    ("switching", "recall_threshold", 1.0, "(0, 1)"),
    ("stepwise", "split_threshold", 0.0, "(0, 1)"),
    ("stepwise", "split_threshold", 1.0, "(0, 1)"),
    ("stepwise", "split_threshold", math.nan, "(0, 1)"),
    ("switching", "memory_update", "target", "always, memorize_only"),
    ("stepwise", "memory_update", "always", "target, both"),
    ("stepwise", "split_init", "one", "copy, zero"),
    ("stepwise", "consistency", "max", "sample, greedy"),
])
def test_invalid_parameter_raises_naming_parameter_and_range(
        learner: str, name: str, value: object, expect: str) -> None:
    with pytest.raises(ParameterError) as info:
        params_from_mapping(learner, {name: value})
    msg = str(info.value)
    assert f"'{name}'" in msg and expect in msg
    assert "\n" not in msg


def test_constructing_params_validates_too() -> None:
    with pytest.raises(ParameterError, match=r"'alpha'.*\(0, 1\]"):
        SwitchingParams(alpha=2.0)
    with pytest.raises(ParameterError, match="'split_threshold'"):
        StepwiseParams(split_threshold=1.2)


def test_unknown_parameter_name_lists_the_valid_ones() -> None:
    with pytest.raises(ParameterError) as info:
        params_from_mapping("stepwise", {"recall_threshold": 0.5})
    msg = str(info.value)
    assert "'recall_threshold'" in msg
    for valid in ("alpha", "tau", "q_init", "split_threshold", "split_init",
                  "consistency", "memory_update"):
        assert valid in msg


def test_params_from_mapping_converts_strings_by_field_type() -> None:
    p = params_from_mapping("stepwise", parse_set(["alpha=0.2", "split_init=zero",
                                                   "tau = 1"]))
    assert isinstance(p, StepwiseParams)
    assert p.alpha == 0.2 and p.split_init == "zero" and p.tau == 1.0
    assert type(p.tau) is float
    assert params_from_mapping("switching", {"alpha": 1}).alpha == 1.0
    with pytest.raises(ParameterError, match=r"'alpha'.*not a number"):
        params_from_mapping("switching", {"alpha": "fast"})
    with pytest.raises(ParameterError, match=r"'alpha'.*not a number"):
        params_from_mapping("switching", {"alpha": True})


def test_params_round_trip_through_session_start_dict() -> None:
    p = StepwiseParams(alpha=0.3, consistency="greedy", memory_update="both")
    d = p.to_dict()
    assert all(isinstance(v, bool | int | float | str) for v in d.values())
    assert params_from_mapping("stepwise", d) == p
    assert params_from_mapping("stepwise", {k: str(v) for k, v in d.items()}) == p


@pytest.mark.parametrize("item", ["alpha", "=0.2", "", " =1"])
def test_parse_set_rejects_malformed_items(item: str) -> None:
    with pytest.raises(ParameterError, match="NAME=VALUE"):
        parse_set([item])


def test_parse_set_rejects_a_name_given_twice() -> None:
    with pytest.raises(ParameterError, match="'alpha' is set twice"):
        parse_set(["alpha=0.1", "alpha=0.2"])
    assert parse_set(["a=b=c"]) == {"a": "b=c"}


# ---------------------------------------------------------------- registry, start


def test_registry_has_both_learners() -> None:
    assert names() == ("switching", "stepwise")
    for n in names():
        lrn = get(n)
        assert lrn.name == n
        assert lrn.params_type in (SwitchingParams, StepwiseParams)


def test_unknown_learner_lists_valid_names() -> None:
    with pytest.raises(ParameterError, match=r"unknown learner 'qlearn'.*switching, stepwise"):
        get("qlearn")


def test_make_start_spells_out_every_parameter() -> None:
    s = make_start("switching", {"alpha": "0.2"}, 7, None, "p01", experiment="exp1")
    assert (s.seq, s.turn, s.learner, s.seed, s.participant) == (0, 0, "switching", 7, "p01")
    assert s.params == SwitchingParams(alpha=0.2).to_dict()
    assert s.world == default_world()
    assert s.dalog_version == dalog.__version__
    assert s.experiment == "exp1"
    assert make_start("stepwise", None, 0, None, "p").params == StepwiseParams().to_dict()
    with pytest.raises(ParameterError, match="not those of learner"):
        make_start("stepwise", SwitchingParams(), 0, None, "p")
    with pytest.raises(ParameterError, match="seed"):
        make_start("stepwise", None, -1, None, "p")


def test_init_reads_params_from_the_start_event() -> None:
    lrn = get("stepwise")
    state = lrn.init(start("stepwise", split_threshold=0.5, q_init=0.25))
    assert lrn.params_of(state) == StepwiseParams(split_threshold=0.5, q_init=0.25)
    assert lrn.q_table(state, "motion")["ka"] == {"nod": 0.25, "shake": 0.25, "none": 0.25}
    with pytest.raises(ParameterError, match="not 'stepwise'"):
        lrn.init(start("switching"))
