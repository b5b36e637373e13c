"""The stepwise learner (Experiment 2): consistency belief, scaffolding detection,
state-space reconstruction, memorization policy change."""

from __future__ import annotations

from typing import Any

import pytest

from dalog.events import Decision, DerivedEvent, PolicyChange, QSnapshot, StateSplit
from dalog.learners import STEPWISE, StepwiseState
from dalog.learners.base import softmax

from scripted import perception, reward, start, utterance

LRN = STEPWISE
# Q 1.0 for one action, 0 for the others: p = e^6.25 / (e^6.25 + n - 1)
P_SURE3 = softmax((1.0, 0.0, 0.0), 0.16)[0]  # 0.9961...
P_SURE2 = softmax((1.0, 0.0), 0.16)[0]  # 0.9981...


def fresh(seed: int = 0, **params: Any) -> StepwiseState:
    return LRN.init(start("stepwise", seed=seed, **params))


def sure(state: StepwiseState, block: str, key: str, action: str) -> StepwiseState:
    """Make ``action`` near-certain in state ``key`` of ``block``."""
    actions = LRN.actions_of(state, block)
    return LRN.with_q(state, block, key, {a: 1.0 if a == action else 0.0 for a in actions})


def turn(state: StepwiseState, t: int, obj: str, word: str, particle: str, r: int
         ) -> tuple[StepwiseState, Decision, tuple[DerivedEvent, ...]]:
    state, _ = LRN.step(state, perception(t, obj, 100 * t))
    state, (d,) = LRN.step(state, utterance(t, obj, word, particle, 100 * t + 1))
    assert isinstance(d, Decision)
    state, out = LRN.step(state, reward(t, r, 100 * t + 3))
    return state, d, out


def of(out: tuple[DerivedEvent, ...], cls: type[Any]) -> list[Any]:
    return [e for e in out if isinstance(e, cls)]


def snap(out: tuple[DerivedEvent, ...], block: str) -> QSnapshot:
    s = next(e for e in of(out, QSnapshot) if e.block == block)
    assert isinstance(s, QSnapshot)
    return s


def test_every_pair_exists_from_the_start() -> None:
    state = fresh(q_init=0.5)
    assert LRN.q_table(state, "memory") == {
        f"{o}_{w}": {"consistent": 0.5, "inconsistent": 0.5}
        for o in ("apple", "banana") for w in ("apple", "banana", "tasty")}
    assert list(LRN.q_table(state, "motion")) == ["yo", "ne", "ka"]


def test_decision_records_belief_state_keys_and_draws() -> None:
    state = sure(fresh(seed=3), "memory", "apple_banana", "inconsistent")
    state, _ = LRN.step(state, perception(1, "apple"))
    _, (d,) = LRN.step(state, utterance(1, "apple", "banana", "ka"))
    assert isinstance(d, Decision)
    assert list(d.blocks) == ["memory", "motion", "speech"]
    assert d.blocks["memory"].state == "apple_banana"
    assert d.belief == "no" and d.blocks["memory"].action == "inconsistent"
    assert d.blocks["motion"].state == "ka" and d.blocks["speech"].state == "ka"
    assert d.motion == d.blocks["motion"].action and d.speech == d.blocks["speech"].action
    assert d.recall_probability is None and d.verified is None


@pytest.mark.parametrize(("threshold", "splits"), [
    (0.3, {"motion", "speech"}),  # 1/3 > 0.3 and 0.5 > 0.3
    (1 / 3, {"speech"}),  # motion at the threshold: no split
    (0.5, set()),  # speech at the threshold: no split
    (0.9, set()),
])
def test_no_split_when_chosen_probability_is_at_or_below_threshold(
        threshold: float, splits: set[str]) -> None:
    """Fresh probabilities are 1/3 (motion) and 1/2 (speech); a negative reward splits
    a block's state only when the chosen action's probability exceeds the threshold."""
    state, d, out = turn(fresh(split_threshold=threshold), 1, "apple", "apple", "ka", -1)
    assert d.blocks["motion"].probabilities[d.motion] == 1 / 3
    assert d.blocks["speech"].probabilities[d.speech] == 0.5
    assert {s.block for s in of(out, StateSplit)} == splits
    assert {b for b in ("motion", "speech") if LRN.is_split(state, b, "ka")} == splits


def test_split_on_first_negative_reward_above_threshold_only_that_block_and_particle() -> None:
    state = sure(fresh(), "motion", "ka", "nod")  # p(nod) 0.996 > 0.8; speech p 0.5
    state, d, out = turn(state, 1, "apple", "apple", "ka", +1)
    assert d.motion == "nod" and of(out, StateSplit) == []  # positive reward: no split
    state, d, out = turn(state, 2, "apple", "apple", "ka", -1)
    assert d.motion == "nod"
    (split,) = of(out, StateSplit)
    assert (split.block, split.parent, split.children) == ("motion", "ka", ("ka_yes", "ka_no"))
    assert split.action == "nod"
    assert split.probability == d.blocks["motion"].probabilities["nod"]
    assert LRN.is_split(state, "motion", "ka")
    assert not LRN.is_split(state, "speech", "ka")
    assert not LRN.is_split(state, "motion", "yo") and not LRN.is_split(state, "motion", "ne")
    assert list(snap(out, "motion").states) == ["yo", "ne", "ka", "ka_yes", "ka_no"]
    assert list(snap(out, "speech").states) == ["yo", "ne", "ka"]


def test_split_state_does_not_split_again() -> None:
    state = sure(fresh(), "motion", "ka", "nod")
    state, _, out = turn(state, 1, "apple", "apple", "ka", -1)
    assert len(of(out, StateSplit)) == 1
    state = sure(state, "motion", "ka_yes", "nod")
    state = sure(state, "memory", "apple_apple", "consistent")
    state, d, out = turn(state, 2, "apple", "apple", "ka", -1)
    assert d.blocks["motion"].state == "ka_yes"
    assert of(out, StateSplit) == []


def test_children_start_as_copies_of_the_parent_after_the_update() -> None:
    state = sure(fresh(), "motion", "ka", "nod")
    _, _, out = turn(state, 1, "apple", "apple", "ka", -1)
    states = snap(out, "motion").states
    after = {"nod": 1.0 + 0.1 * (-1.0 - 1.0), "shake": 0.0, "none": 0.0}  # parent updated
    for key in ("ka", "ka_yes", "ka_no"):
        assert {a: v.q for a, v in states[key].items()} == pytest.approx(after)
    assert states["ka_yes"]["nod"].p == states["ka"]["nod"].p


def test_children_start_at_zero_under_split_init_zero() -> None:
    state = sure(fresh(split_init="zero", q_init=0.3), "motion", "ka", "nod")
    _, _, out = turn(state, 1, "apple", "apple", "ka", -1)
    states = snap(out, "motion").states
    assert {a: v.q for a, v in states["ka_yes"].items()} == {"nod": 0.0, "shake": 0.0,
                                                            "none": 0.0}
    assert states["ka_no"]["nod"].p == pytest.approx(1 / 3)
    assert states["ka"]["nod"].q == pytest.approx(0.8)


def test_after_a_split_the_belief_routes_the_turn_to_yes_or_no() -> None:
    state = sure(fresh(), "motion", "ka", "nod")
    state, _, _ = turn(state, 1, "apple", "apple", "ka", -1)
    state = sure(state, "memory", "apple_apple", "consistent")
    state = sure(state, "memory", "apple_banana", "inconsistent")
    state, d, out = turn(state, 2, "apple", "apple", "ka", +1)
    assert d.belief == "yes" and d.blocks["motion"].state == "ka_yes"
    assert d.blocks["speech"].state == "ka"  # speech of ka is not split
    motion = snap(out, "motion").states
    assert motion["ka_yes"][d.motion].q != motion["ka_no"][d.motion].q  # only yes learned
    state, d, _ = turn(state, 3, "apple", "banana", "ka", +1)
    assert d.belief == "no" and d.blocks["motion"].state == "ka_no"
    # other particles still use their own unsplit state
    _, d, _ = turn(state, 4, "apple", "banana", "yo", +1)
    assert d.blocks["motion"].state == "yo"


def test_parent_is_kept_frozen_in_later_snapshots() -> None:
    state = sure(fresh(), "motion", "ka", "nod")
    state, _, out1 = turn(state, 1, "apple", "apple", "ka", -1)
    state, _, out2 = turn(state, 2, "apple", "apple", "ka", -1)
    assert snap(out2, "motion").states["ka"] == snap(out1, "motion").states["ka"]


def test_policy_changes_once_on_the_first_detection_anywhere() -> None:
    state = sure(fresh(), "speech", "ne", "nee")
    state, _, out = turn(state, 1, "banana", "tasty", "ne", +1)
    assert of(out, PolicyChange) == []
    state, _, out = turn(state, 2, "banana", "tasty", "ne", -1)  # speech ne splits
    assert [s.block for s in of(out, StateSplit)] == ["speech"]
    (pc,) = of(out, PolicyChange)
    assert (pc.policy, pc.old, pc.new) == ("memorization", "always_consistent", "reward_driven")
    assert pc.reason == "first scaffolding detection: speech state 'ne'"
    state = sure(state, "motion", "yo", "shake")
    state, _, out = turn(state, 3, "apple", "apple", "yo", -1)  # motion yo splits
    assert [s.block for s in of(out, StateSplit)] == ["motion"]
    assert of(out, PolicyChange) == []


def test_reward_output_order_splits_policy_then_snapshots_with_seq() -> None:
    state = sure(sure(fresh(), "motion", "ka", "nod"), "speech", "ka", "none")
    _, _, out = turn(state, 1, "apple", "apple", "ka", -1)
    assert [type(e).__name__ for e in out] == [
        "StateSplit", "StateSplit", "PolicyChange", "QSnapshot", "QSnapshot", "QSnapshot"]
    assert [e.block for e in of(out, StateSplit)] == ["motion", "speech"]
    assert [e.block for e in of(out, QSnapshot)] == ["memory", "motion", "speech"]
    assert [e.seq for e in out] == list(range(104, 110))
    assert {e.turn for e in out} == {1}


def test_before_the_policy_change_pairs_are_memorized_consistent_whatever_the_reward() -> None:
    state = fresh()
    for t, r in enumerate((-1, +1, -1), start=1):
        state, _, out = turn(state, t, "apple", "banana", "yo", r)
        assert of(out, StateSplit) == []
    q = LRN.q_table(state, "memory")["apple_banana"]
    assert q["consistent"] == pytest.approx(1 - 0.9**3)
    assert q["inconsistent"] == 0.0


def _after_policy_change(**params: Any) -> StepwiseState:
    state = sure(fresh(**params), "speech", "ne", "nee")
    state, _, out = turn(state, 1, "banana", "tasty", "ne", -1)
    assert of(out, PolicyChange)
    return state


@pytest.mark.parametrize(("motion", "r", "target"), [
    ("nod", +1, "consistent"),
    ("nod", -1, "inconsistent"),
    ("none", -1, "inconsistent"),
    ("shake", +1, "inconsistent"),  # r' = -r after a shake
    ("shake", -1, "consistent"),
])
def test_after_the_policy_change_r_prime_decides_consistent_or_inconsistent(
        motion: str, r: int, target: str) -> None:
    state = sure(_after_policy_change(), "motion", "yo", motion)
    before = LRN.q_table(state, "memory")["apple_banana"]
    state, d, _ = turn(state, 2, "apple", "banana", "yo", r)
    assert d.motion == motion
    q = LRN.q_table(state, "memory")["apple_banana"]
    other = "inconsistent" if target == "consistent" else "consistent"
    assert q[target] == pytest.approx(before[target] + 0.1 * (1.0 - before[target]))
    assert q[other] == before[other]


def test_memory_update_both_also_pushes_the_other_action_down() -> None:
    state = sure(_after_policy_change(memory_update="both"), "motion", "yo", "shake")
    state, _, _ = turn(state, 2, "apple", "banana", "yo", +1)
    q = LRN.q_table(state, "memory")["apple_banana"]
    assert q == pytest.approx({"consistent": -0.1, "inconsistent": 0.1})


def test_new_policy_applies_on_the_detecting_turn() -> None:
    state = sure(fresh(), "motion", "ka", "nod")
    state, _, out = turn(state, 1, "apple", "banana", "ka", -1)
    assert of(out, PolicyChange)
    assert snap(out, "memory").states["apple_banana"]["inconsistent"].q == pytest.approx(0.1)
    assert snap(out, "memory").states["apple_banana"]["consistent"].q == 0.0


def test_greedy_consistency_takes_the_argmax_and_ties_go_to_consistent() -> None:
    for seed in range(20):  # whatever the draw
        state = fresh(seed=seed, consistency="greedy")
        state, d, _ = turn(state, 1, "apple", "banana", "yo", 1)
        assert d.belief == "yes" and 0.0 <= d.blocks["memory"].draw < 1.0
        state = LRN.with_q(state, "memory", "apple_banana", {"inconsistent": 0.2})
        _, d, _ = turn(state, 2, "apple", "banana", "yo", 1)
        assert d.belief == "no"
    # sampled beliefs vary with the draw
    beliefs = {turn(fresh(seed=s), 1, "apple", "banana", "yo", 1)[1].belief for s in range(20)}
    assert beliefs == {"yes", "no"}


def test_teacher_forced_keeps_belief_motion_speech_and_rederives_state_keys() -> None:
    """A decision recorded on an unsplit ``ka``, replayed on a learner whose ``ka`` is
    split: the choices are kept, the state key follows the kept belief."""
    state = sure(fresh(), "motion", "ka", "nod")
    split, _, _ = turn(state, 1, "apple", "apple", "ka", -1)
    assert LRN.is_split(split, "motion", "ka")
    unsplit, _, _ = turn(state, 1, "apple", "apple", "ka", +1)
    unsplit, _ = LRN.step(unsplit, perception(2, "banana"))
    _, (recorded,) = LRN.step(unsplit, utterance(2, "banana", "apple", "ka"))
    assert isinstance(recorded, Decision) and recorded.blocks["motion"].state == "ka"
    split, _ = LRN.step(split, perception(2, "banana"))
    split, (d,) = LRN.step(split, utterance(2, "banana", "apple", "ka"), forced=recorded)
    assert isinstance(d, Decision)
    assert (d.belief, d.motion, d.speech) == (recorded.belief, recorded.motion, recorded.speech)
    assert d.blocks["motion"].state == f"ka_{recorded.belief}"
    assert d.blocks["motion"].draw == recorded.blocks["motion"].draw


def _forced_belief(forced_of: Any) -> tuple[Decision, Decision]:
    """(recorded, re-derived) decision of a mid-session turn, forced with ``forced_of``
    applied to the recorded decision."""
    from scripted import NoWithYoTeacher, run_closed_loop, state_before

    events, _ = run_closed_loop("stepwise", NoWithYoTeacher(no_rate=0.5), 11, 40)
    i = next(i for i, e in enumerate(events) if isinstance(e, Decision) and e.turn > 20)
    recorded = events[i]
    assert isinstance(recorded, Decision)
    _, (d,) = LRN.step(state_before(events, i - 1), events[i - 1], forced=forced_of(recorded))
    assert isinstance(d, Decision)
    return recorded, d


@pytest.mark.parametrize("belief", ["yes", "no"])
def test_a_forced_belief_is_kept(belief: str) -> None:
    """The recorded belief is the one replayed, whatever the learner would draw; it is
    read before the memory block's action (here set to say the opposite)."""
    import msgspec

    _, d = _forced_belief(lambda r: msgspec.structs.replace(
        r, belief=belief, blocks={**r.blocks, "memory": msgspec.structs.replace(
            r.blocks["memory"], action="inconsistent" if belief == "yes" else "consistent")}))
    assert d.belief == belief


@pytest.mark.parametrize("action", ["consistent", "inconsistent"])
def test_without_a_belief_the_memory_blocks_action_is_forced(action: str) -> None:
    """A recorded decision without ``belief`` (an older file) still shows its hidden
    choice in the memory block: that action is kept (consistent -> yes)."""
    import msgspec

    _, d = _forced_belief(lambda r: msgspec.structs.replace(
        r, belief=None, blocks={**r.blocks, "memory": msgspec.structs.replace(
            r.blocks["memory"], action=action)}))
    assert d.belief == ("yes" if action == "consistent" else "no")
    assert d.blocks["memory"].action == action


def test_without_belief_or_memory_block_the_belief_is_the_learners_own_draw() -> None:
    """A decision of another learner shows no hidden choice: the belief is sampled from
    the learner's own draw, so it equals the one the unforced session drew."""
    import msgspec

    recorded, d = _forced_belief(lambda r: msgspec.structs.replace(
        r, belief=None, blocks={k: v for k, v in r.blocks.items() if k != "memory"}))
    assert d.belief == recorded.belief


@pytest.mark.parametrize("consistency", ["sample", "greedy"])
def test_without_belief_or_memory_block_the_belief_follows_the_consistency_rule(
        consistency: str) -> None:
    """The fallback belief is chosen as the learner itself chooses: drawn under
    ``consistency=sample`` (a draw above 0.5 on an even memory says no), the argmax under
    ``greedy`` (the tie goes to yes)."""
    import msgspec

    from dalog.learners.rng import uniform

    seed = next(s for s in range(100) if uniform(s, 1, "memory") > 0.5)
    state, _ = LRN.step(fresh(seed, consistency=consistency), perception(1, "apple", 1))
    said = utterance(1, "apple", "apple", "yo", 2)
    _, (own,) = LRN.step(state, said)
    assert isinstance(own, Decision)
    assert own.blocks["memory"].probabilities == {"consistent": 0.5, "inconsistent": 0.5}
    forced = msgspec.structs.replace(
        own, belief=None, blocks={k: v for k, v in own.blocks.items() if k != "memory"})
    _, (d,) = LRN.step(state, said, forced=forced)
    assert isinstance(d, Decision)
    assert d.belief == own.belief == ("no" if consistency == "sample" else "yes")
