"""What each learner tells a caller who names something it does not have, what a forced
replay checks, and which generator draws a session's choices.

Protects: ``with_q``, ``q_table`` and ``is_split`` name the block, the state or action and
list what exists (a researcher editing a Q table in a notebook reads these lines); a
forced decision of another input names both inputs; a forced action the learner does not
know names its block; switching samples its process when the forced decision did not
record one; switching's motion divergence follows its process (memorize: nod; recall:
the verification, none when unverified); each learner draws with the generator its
session start names (``rng``), so an old recording replays with its own draws.
"""

from __future__ import annotations

from typing import Any

import msgspec
import pytest

from dalog.errors import ParameterError, ProtocolError
from dalog.events import BlockChoice, Decision
from dalog.learners import get
from dalog.learners.rng import VERSIONS, uniform

from scripted import message_of, perception, start, utterance

LEARNERS = ("stepwise", "switching")
BLOCKS = {"stepwise": "memory, motion, speech", "switching": "process, speech, memory"}


def _state(learner: str, **params: Any) -> Any:
    lrn = get(learner)
    state = lrn.init(start(learner, seed=3, **params))
    state, _ = lrn.step(state, perception(1, "apple", 1))
    return state


def _message(call: Any) -> str:
    return message_of(call, ParameterError, ProtocolError)


@pytest.mark.parametrize(("learner", "other"), [("stepwise", "switching"),
                                                 ("switching", "stepwise")])
def test_a_learner_refuses_another_learners_start(learner: str, other: str) -> None:
    assert _message(lambda: get(learner).init(start(other))) == (
        f"session start is for learner '{other}', not '{learner}'")


@pytest.mark.parametrize("learner", LEARNERS)
def test_an_unknown_block_lists_the_blocks(learner: str) -> None:
    lrn, state = get(learner), _state(learner)
    expected = f"{learner} has no block 'wings' (blocks: {BLOCKS[learner]})"
    assert _message(lambda: lrn.q_table(state, "wings")) == expected
    assert _message(lambda: lrn.actions_of(state, "wings")) == expected


def test_switching_names_the_actions_of_each_block() -> None:
    lrn, state = get("switching"), _state("switching")
    assert lrn.actions_of(state, "process") == ("memorize", "recall")
    assert lrn.actions_of(state, "speech") == ("nee", "none")
    assert lrn.actions_of(state, "memory") == ("apple", "banana", "tasty")


@pytest.mark.parametrize(("learner", "block", "states"), [
    ("stepwise", "motion", "yo, ne, ka"), ("switching", "process", "yo, ne, ka")])
def test_with_q_names_the_state_and_the_action_it_lacks(learner: str, block: str,
                                                         states: str) -> None:
    lrn, state = get(learner), _state(learner)
    in_use = " in use" if learner == "stepwise" else ""
    assert _message(lambda: lrn.with_q(state, block, "wa", {})) == (
        f"{learner} block '{block}' has no state 'wa'{in_use} (states: {states})")
    actions = ", ".join(lrn.actions_of(state, block))
    assert _message(lambda: lrn.with_q(state, block, "yo", {"wave": 1.0})) == (
        f"{learner} block '{block}' has no action 'wave' (actions: {actions})")


def test_stepwise_says_which_blocks_split() -> None:
    lrn, state = get("stepwise"), _state("stepwise")
    assert lrn.is_split(state, "speech", "yo") is False
    assert _message(lambda: lrn.is_split(state, "memory", "yo")) == (
        "stepwise block 'memory' does not split (motion, speech)")


def _first_decision(learner: str, **params: Any) -> tuple[Any, Decision]:
    lrn, state = get(learner), _state(learner, **params)
    state_before = state
    _, (decision, *_) = lrn.step(state, utterance(1, "apple", "apple", "yo", 2))
    return state_before, decision


@pytest.mark.parametrize("learner", LEARNERS)
def test_a_forced_decision_of_another_input_names_both(learner: str) -> None:
    state, decision = _first_decision(learner)
    other = msgspec.structs.replace(decision, object="banana")
    assert _message(lambda: get(learner).step(
        state, utterance(1, "apple", "apple", "yo", 2), other)) == (
        "utterance at turn 1 (seq 2): the forced decision answers (object, word, particle) = "
        "('banana', 'apple', 'yo'), but the input is ('apple', 'apple', 'yo')")


@pytest.mark.parametrize(("learner", "block", "known"), [
    ("stepwise", "motion", "nod, shake, none"), ("stepwise", "speech", "nee, none"),
    ("stepwise", "memory", "consistent, inconsistent"),
    ("switching", "process", "memorize, recall"), ("switching", "speech", "nee, none")])
def test_a_forced_action_the_learner_does_not_know_names_its_block(learner: str, block: str,
                                                                   known: str) -> None:
    state, decision = _first_decision(learner)
    if block in ("motion", "speech"):
        forced = msgspec.structs.replace(decision, **{block: "wave"})
    else:
        blocks = dict(decision.blocks)
        blocks[block] = msgspec.structs.replace(blocks[block], action="wave")
        # stepwise reads the memory block's action only when no belief is recorded
        forced = msgspec.structs.replace(decision, blocks=blocks, belief=None)
    assert _message(lambda: get(learner).step(
        state, utterance(1, "apple", "apple", "yo", 2), forced)) == (
        f"utterance at turn 1 (seq 2): the forced decision's {block} action 'wave' is not "
        f"one of {known}")


def test_switching_samples_a_process_the_forced_decision_did_not_record() -> None:
    state, decision = _first_decision("switching")
    without = msgspec.structs.replace(
        decision, blocks={"speech": decision.blocks["speech"]})
    _, (replayed, *_) = get("switching").step(
        state, utterance(1, "apple", "apple", "yo", 2), without)
    assert replayed.blocks["process"] == decision.blocks["process"]


def _switching(process: str, motion: str, verified: bool | None) -> Decision:
    probs = {"memorize": 1.0, "recall": 0.0} if process == "memorize" else {
        "memorize": 0.0, "recall": 1.0}
    return Decision(seq=2, turn=1, object="apple", word="apple", particle="yo", blocks={
        "process": BlockChoice(state="yo", action=process, probabilities=probs, draw=0.5)},
        motion=motion, speech="none", verified=verified)


@pytest.mark.parametrize(("process", "motion", "verified", "diverges"), [
    ("memorize", "nod", None, False), ("memorize", "shake", None, True),
    ("recall", "nod", True, False), ("recall", "shake", True, True),
    ("recall", "shake", False, False), ("recall", "nod", False, True),
    ("recall", "none", None, False), ("recall", "nod", None, False)])
def test_switching_motion_follows_its_process(process: str, motion: str,
                                             verified: bool | None, diverges: bool) -> None:
    got = get("switching").divergences(_switching(process, motion, verified))
    assert ("motion" in got) is diverges


@pytest.mark.parametrize("learner", LEARNERS)
def test_a_learner_draws_with_the_generator_its_start_names(learner: str) -> None:
    for version in VERSIONS:
        lrn = get(learner)
        state = lrn.init(msgspec.structs.replace(start(learner, seed=3), rng=version))
        state, _ = lrn.step(state, perception(1, "apple", 1))
        _, (decision, *_) = lrn.step(state, utterance(1, "apple", "apple", "yo", 2))
        for block, choice in decision.blocks.items():
            assert choice.draw == uniform(3, 1, block, version), (version, block)
