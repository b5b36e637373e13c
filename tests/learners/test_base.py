"""The helpers every learner shares (``dalog.learners.base``): the messages of a forced
replay that cannot be forced, and what counts as a block's divergence.

Protects: a forced replay names the input it stopped at and, for an action the learner
does not know, the actions it knows; a decision without the block is no divergence (a
learner does not diverge in a block it did not record); a block whose probabilities lack
an action is a ProtocolError naming the decision, the block and the action; greedy
divergence compares with the argmax, not with the draw; a learner's state holds at most
the one earlier state an Undo returns to.
"""

from __future__ import annotations

import pytest

from dalog.errors import ProtocolError
from dalog.events import BlockChoice, Decision
from dalog.learners import get
from dalog.learners.base import (
    MissingForcedError,
    block_divergence,
    forced_action,
    missing_forced,
)

from scripted import perception, reward, start, utterance

ACTIONS = ("nod", "shake", "none")


def _decision(blocks: dict[str, BlockChoice]) -> Decision:
    return Decision(seq=7, turn=3, object="apple", word="apple", particle="yo", blocks=blocks,
                    motion="nod", speech="none")


def test_a_forced_replay_without_its_decision_names_the_input() -> None:
    err = missing_forced(utterance(3, "apple", "apple", "yo", seq=6))
    assert isinstance(err, MissingForcedError)
    assert str(err) == ("utterance at turn 3 (seq 6): forced replay needs the recorded decision "
                        "that followed it, and the stream has none")


def test_a_forced_action_the_learner_does_not_know_lists_the_known() -> None:
    event = utterance(3, "apple", "apple", "yo", seq=6)
    assert forced_action(event, "motion", ACTIONS, "shake") == 1
    with pytest.raises(ProtocolError) as info:
        forced_action(event, "motion", ACTIONS, "wave")
    assert str(info.value) == ("utterance at turn 3 (seq 6): the forced decision's motion "
                               "action 'wave' is not one of nod, shake, none")


def test_a_block_the_decision_did_not_record_does_not_diverge() -> None:
    assert block_divergence(_decision({}), "motion", ACTIONS) is False


def test_a_block_without_the_probability_of_an_action_is_refused() -> None:
    choice = BlockChoice(state="yo", action="nod", probabilities={"nod": 0.5, "shake": 0.5},
                         draw=0.1)
    with pytest.raises(ProtocolError) as info:
        block_divergence(_decision({"motion": choice}), "motion", ACTIONS)
    assert str(info.value) == ("decision at turn 3 (seq 7): block 'motion' has no probability "
                               "for action 'none'")


def test_divergence_is_the_draw_or_the_argmax_against_the_recorded_action() -> None:
    probs = {"nod": 0.3, "shake": 0.6, "none": 0.1}
    drew_nod = BlockChoice(state="yo", action="nod", probabilities=probs, draw=0.1)
    assert block_divergence(_decision({"motion": drew_nod}), "motion", ACTIONS) is False
    assert block_divergence(_decision({"motion": drew_nod}), "motion", ACTIONS, greedy=True)
    drew_shake = BlockChoice(state="yo", action="shake", probabilities=probs, draw=0.1)
    assert block_divergence(_decision({"motion": drew_shake}), "motion", ACTIONS)


@pytest.mark.parametrize("learner", ["stepwise", "switching"])
def test_a_state_holds_at_most_the_one_state_an_undo_returns_to(learner: str) -> None:
    """After a reward the state keeps the state before it (for an Undo); the next
    perception lets it go, so a long session does not hold every earlier state."""
    lrn = get(learner)
    state = lrn.init(start(learner, seed=2))
    for t in (1, 2, 3):
        state, _ = lrn.step(state, perception(t, "apple", 10 * t))
        assert state.before_reward is None
        state, _ = lrn.step(state, utterance(t, "apple", "apple", "yo", 10 * t + 1))
        state, _ = lrn.step(state, reward(t, 1, 10 * t + 3))
        assert state.before_reward is not None
        assert state.before_reward.before_reward is None
