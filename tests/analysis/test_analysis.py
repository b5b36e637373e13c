"""dalog.analysis on hand-built event streams whose answers are worked out by hand."""

from __future__ import annotations

import copy
import itertools
import math
from collections.abc import Sequence

import numpy as np
import polars as pl
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from polars.testing import assert_frame_equal

from dalog import analysis as an
from dalog import events as ev
from dalog.tables.export import concat_tables, tables
from dalog.world import default_world

ALPHA, TAU = 0.1, 0.16
ACTIONS = {"motion": ("nod", "shake", "none"), "speech": ("nee", "none")}


def softmax(q: Sequence[float]) -> list[float]:
    m = max(q)
    e = [math.exp((x - m) / TAU) for x in q]
    return [x / sum(e) for x in e]


class Stream:
    """A stepwise-like session written by hand: eq. (1)/(2) on the chosen state only.

    The tables only have to be plausible, not a real learner's: the analysis reads what
    the recording says.
    """

    def __init__(self, participant: str = "p1", learner: str = "stepwise") -> None:
        self.events: list[tuple[ev.Event, int]] = []
        self.learner = learner
        self.q: dict[str, dict[str, dict[str, float]]] = {
            b: {p: dict.fromkeys(acts, 0.0) for p in ("yo", "ne", "ka")}
            for b, acts in ACTIONS.items()}
        self.frozen: dict[str, set[str]] = {"motion": set(), "speech": set()}
        self.split: dict[str, set[str]] = {"motion": set(), "speech": set()}
        self.add(ev.SessionStart(rng="dalog.rng.v2",
            seq=0, turn=0, learner=learner, params={"alpha": ALPHA},
                                 seed=7, world=default_world(), participant=participant,
                                 dalog_version="test"))

    @property
    def seq(self) -> int:
        return len(self.events)

    def add(self, event: ev.Event) -> None:
        self.events.append((event, 1_000_000 * self.seq))

    def decide(self, t: int, obj: str, word: str, particle: str, motion: str, speech: str,
               label: str, attempt: int = 0) -> dict[str, str]:
        states = {b: (f"{particle}_{label}" if particle in self.split[b] else particle)
                  for b in ACTIONS}
        blocks = {}
        for b, acts in ACTIONS.items():
            p = softmax([self.q[b][states[b]][a] for a in acts])
            blocks[b] = ev.BlockChoice(state=states[b], action=motion if b == "motion"
                                       else speech, probabilities=dict(zip(acts, p,
                                                                           strict=True)),
                                       draw=0.5)
        self.add(ev.Decision(seq=self.seq, turn=t, object=obj, word=word, particle=particle,
                             blocks=blocks, motion=motion, speech=speech, belief=label,  # type: ignore[arg-type]
                             attempt=attempt))
        return states

    def turn(self, t: int, obj: str, word: str, particle: str, label: str, motion: str,
             speech: str, reward: int | None, *, correct_utterance: tuple[str, str] | None
             = None, correct_object: tuple[str, str] | None = None,
             split: str | None = None, undone: tuple[int, str | None] | None = None) -> None:
        """One turn. ``correct_*`` = (what was first perceived/heard, its label): the
        turn starts with it and an operator correction sets (obj/word, label).
        ``undone`` = (value, split) of a mis-keyed reward given first and then undone."""
        first_obj = correct_object[0] if correct_object else obj
        first_word = correct_utterance[0] if correct_utterance else word
        first_label = (correct_utterance or correct_object or (None, label))[1]
        self.add(ev.Perception(seq=self.seq, turn=t, object=first_obj, source="camera"))
        self.add(ev.Utterance(seq=self.seq, turn=t, text=f"{first_word} {particle}",
                              word=first_word, particle=particle, label=first_label))  # type: ignore[arg-type]
        corrected = correct_utterance is not None or correct_object is not None
        if corrected:  # the first decision, on what was first perceived and heard
            self.decide(t, first_obj, first_word, particle,
                        "shake" if motion != "shake" else "nod", speech, first_label)
        if correct_utterance:
            self.add(ev.Correction(seq=self.seq, turn=t, target="utterance", text=f"{word}",
                                   word=word, particle=particle, label=label))  # type: ignore[arg-type]
        if correct_object:
            self.add(ev.Correction(seq=self.seq, turn=t, target="perception", object=obj,
                                   label=label))  # type: ignore[arg-type]
        states = self.decide(t, obj, word, particle, motion, speech, label,
                             attempt=int(corrected))
        if undone is not None:
            saved = copy.deepcopy((self.q, self.split))
            undone_seq = self.seq
            self.reward(t, states, motion, speech, *undone)
            self.add(ev.Undo(seq=self.seq, turn=t, undone_seq=undone_seq))
            self.q, self.split = saved
            self.snapshots(t)
        if reward is not None:
            self.reward(t, states, motion, speech, reward, split)

    def reward(self, t: int, states: dict[str, str], motion: str, speech: str, reward: int,
               split: str | None) -> None:
        self.add(ev.Reward(seq=self.seq, turn=t, value=reward, judged_turn=t))  # type: ignore[arg-type]
        for b, chosen in (("motion", motion), ("speech", speech)):
            row = self.q[b][states[b]]
            row[chosen] += ALPHA * (reward - row[chosen])
        if split is not None:
            self.add(ev.StateSplit(seq=self.seq, turn=t, block="motion", parent=split,
                                   children=(f"{split}_yes", f"{split}_no"), action=motion,
                                   probability=0.85))
            for child in ("yes", "no"):
                self.q["motion"][f"{split}_{child}"] = dict(self.q["motion"][split])
            self.split["motion"].add(split)
        self.snapshots(t)

    def snapshots(self, t: int) -> None:
        for b, acts in ACTIONS.items():
            snap = {}
            for s, row in self.q[b].items():
                p = softmax([row[a] for a in acts])
                snap[s] = {a: ev.ActionValue(q=row[a], p=pi)
                           for a, pi in zip(acts, p, strict=True)}
            self.add(ev.QSnapshot(seq=self.seq, turn=t, block=b, states=snap))

    def end(self, turns: int) -> None:
        self.add(ev.SessionEnd(seq=self.seq, turn=turns, reason="completed", turns=turns))

    def tables(self, file: str) -> dict[str, pl.DataFrame]:
        return tables(self.events, file=file)


# The short session of the tests (stepwise; belief = label throughout):
#   t  object  word    particle label motion speech reward
SHORT = [
    (1, "apple", "apple", "yo", "yes", "nod", "none", 1),
    (2, "apple", "tasty", "ne", "yes", "nod", "nee", 1),
    (3, "apple", "apple", "ka", "yes", "none", "nee", 1),      # situation A +
    (4, "banana", "banana", "ka", "yes", "nod", "none", 1),
    (5, "banana", "banana", "ka", "yes", "none", "nee", 1),    # A +
    (6, "apple", "apple", "ka", "yes", "nod", "none", 1),
    (7, "banana", "banana", "yo", "yes", "nod", "none", 1),
    (8, "apple", "apple", "ka", "yes", "none", "nee", -1),     # A -  (tightening)
    (9, "banana", "banana", "ka", "yes", "nod", "none", 1),
    (10, "apple", "apple", "ka", "yes", "none", "nee", -1),    # A -
    (11, "banana", "banana", "ne", "yes", "nod", "nee", 1),
    (12, "apple", "apple", "ka", "yes", "nod", "none", 1),     # 8th ka: all Yes so far
    (13, "apple", "banana", "ka", "no", "shake", "none", 1),   # ka No from here on
    (14, "banana", "apple", "ka", "no", "nod", "none", -1),    # perception corrected; split
    (15, "apple", "banana", "ka", "no", "shake", "none", 1),
    (16, "banana", "tasty", "yo", "yes", "nod", "none", 1),
    (17, "banana", "apple", "ka", "no", "shake", "none", 1),
    (18, "apple", "banana", "ka", "no", "nod", "none", -1),
    (19, "banana", "apple", "ka", "no", "shake", "none", 1),
    (20, "apple", "banana", "ka", "no", "shake", "none", 1),   # utterance corrected
    (21, "banana", "apple", "ka", "no", "shake", "none", 1),
    (22, "apple", "banana", "yo", "no", "nod", "none", -1),
    (23, "banana", "banana", "ne", "yes", "nod", "nee", 1),
]


def short_session(participant: str = "p1") -> Stream:
    s = Stream(participant)
    for t, obj, word, part, lab, motion, speech, r in SHORT:
        kw: dict[str, object] = {}
        if t == 14:  # the camera saw an apple (a Yes-utterance); the operator fixed it
            kw = {"correct_object": ("apple", "yes"), "split": "ka"}
        if t == 20:  # heard "apple desu ka" (Yes); it was "banana desu ka" (No)
            kw = {"correct_utterance": ("apple", "yes")}
        s.turn(t, obj, word, part, lab, motion, speech, r, **kw)  # type: ignore[arg-type]
    # Turn 24 is begun but never rewarded (the person stopped): not an answered turn.
    s.turn(24, "apple", "apple", "yo", "yes", "nod", "none", None)
    s.end(24)
    return s


def short_session_with_undos() -> Stream:
    """The short session with three mis-keyed rewards, each undone: turn 5 (- then +),
    turn 14 (+ with a split of yo, then the recorded - with the split of ka) and turn 24
    (+, undone, then the person stopped: still not an answered turn)."""
    s = Stream("p1")
    for t, obj, word, part, lab, motion, speech, r in SHORT:
        kw: dict[str, object] = {}
        if t == 5:
            kw = {"undone": (-r, None)}
        if t == 14:
            kw = {"correct_object": ("apple", "yes"), "split": "ka", "undone": (1, "yo")}
        if t == 20:
            kw = {"correct_utterance": ("apple", "yes")}
        s.turn(t, obj, word, part, lab, motion, speech, r, **kw)  # type: ignore[arg-type]
    s.turn(24, "apple", "apple", "yo", "yes", "nod", "none", None, undone=(1, None))
    s.end(24)
    return s


@pytest.fixture(scope="module")
def short() -> dict[str, pl.DataFrame]:
    return short_session().tables("short.mcap")


def other_sessions() -> list[dict[str, pl.DataFrame]]:
    a = Stream("p0")
    for t, lab, r in [(1, "yes", 1), (2, "no", -1), (3, "yes", 1)]:
        a.turn(t, "apple", "apple" if lab == "yes" else "banana", "ne", lab, "nod", "nee", r)
    a.end(3)
    b = Stream("p2", learner="switching")
    b.turn(1, "banana", "banana", "ka", "yes", "nod", "none", 1)
    b.end(1)
    return [a.tables("a.mcap"), b.tables("b.mcap")]


def empty_session() -> dict[str, pl.DataFrame]:
    s = Stream("p-empty")
    s.end(0)
    return s.tables("empty.mcap")


def unrewarded_session() -> dict[str, pl.DataFrame]:
    s = Stream("p-noreward")
    s.turn(1, "apple", "apple", "yo", "yes", "nod", "none", None)
    s.end(1)
    return s.tables("noreward.mcap")


# --------------------------------------------------------------------------- turns


def test_turns_has_one_row_per_answered_turn_with_corrected_inputs(short: dict) -> None:
    t = an.turns(short)
    assert t["turn"].to_list() == list(range(1, 24))  # turn 24 was never rewarded
    assert list(t.schema) == list(an.TURN_SCHEMA)
    row14 = t.filter(pl.col("turn") == 14).row(0, named=True)
    # The perception correction replaced the object and the label; the reward judged
    # the second decision (nod), not the first (shake).
    assert (row14["object"], row14["label"], row14["motion"], row14["corrected"]) == \
        ("banana", "no", "nod", True)
    row20 = t.filter(pl.col("turn") == 20).row(0, named=True)
    assert (row20["word"], row20["label"], row20["corrected"]) == ("banana", "no", True)
    assert t["corrected"].sum() == 2
    assert t["reward"].to_list() == [r for *_, r in SHORT]


# --------------------------------------------------------------------------- Table I


def test_utterance_table_counts_of_the_short_session_by_hand(short: dict) -> None:
    row = an.utterance_table(short).row(0, named=True)
    assert row == {"file": "short.mcap", "participant": "p1", "learner": "stepwise",
                   "turns": 23, "yo_yes": 3, "yo_no": 1, "ne_yes": 3, "ne_no": 0,
                   "ka_yes": 8, "ka_no": 8}


def test_a_corrected_utterance_counts_with_its_corrected_label(short: dict) -> None:
    # Turn 20 was first heard as a Yes-utterance and corrected to a No-utterance; turn
    # 14's object was corrected (Yes -> No). Without corrections ka would be 10 / 6.
    uncorrected = {k: v for k, v in short.items() if k != "correction"}
    assert an.utterance_table(uncorrected).select("ka_yes", "ka_no").row(0) == (10, 6)
    assert an.utterance_table(short).select("ka_yes", "ka_no").row(0) == (8, 8)


def test_utterance_table_takes_particles_from_the_world(short: dict) -> None:
    cols = an.utterance_table(short).columns
    assert cols[4:] == ["yo_yes", "yo_no", "ne_yes", "ne_no", "ka_yes", "ka_no"]
    assert an.utterance_table(short, particles=["ka"]).columns[4:] == ["ka_yes", "ka_no"]


# --------------------------------------------------------------------------- Table II


def p_first(q: Sequence[float]) -> float:
    return softmax(q)[0]


def test_outcomes_final_probabilities_by_hand(short: dict) -> None:
    out = an.outcomes(short)
    got = {(r["block"], r["state"], r["action"]): r["p"] for r in out.iter_rows(named=True)}
    # speech/ne chose nee three times, all rewarded +: Q = 1 - 0.9**3.
    assert got[("speech", "ne", "nee")] == pytest.approx(p_first([1 - 0.9**3, 0.0]))
    # motion/ka was split at turn 14: frozen, left out; its children are in.
    assert ("motion", "ka", "nod") not in got
    assert {s for b, s, _ in got if b == "motion"} == {"yo", "ne", "ka_yes", "ka_no"}
    # ka_no after the split: copy of ka after turn 14, then shake + at 15, 17, 19, 20, 21
    # and nod - at 18.
    q_nod = q_none = q_shake = 0.0
    for r in (1, 1, 1, 1, -1):              # ka nod: turns 4, 6, 9, 12, 14
        q_nod += ALPHA * (r - q_nod)
    for r in (1, 1, -1, -1):                # ka none: turns 3, 5, 8, 10
        q_none += ALPHA * (r - q_none)
    q_shake += ALPHA * (1 - q_shake)        # ka shake: turn 13
    q_nod += ALPHA * (-1 - q_nod)           # ka_no nod: turn 18
    for _ in range(5):                      # ka_no shake: 15, 17, 19, 20, 21
        q_shake += ALPHA * (1 - q_shake)
    assert got[("motion", "ka_no", "shake")] == pytest.approx(
        softmax([q_nod, q_shake, q_none])[1])
    assert set(out["turns"]) == {23} and set(out["at_turn"]) == {23}


def test_outcomes_at_turn_reads_the_snapshot_of_that_turn(short: dict) -> None:
    out = an.outcomes(short, at_turn=12)
    got = {(r["block"], r["state"], r["action"]): r["p"] for r in out.iter_rows(named=True)}
    q_nod = 1 - 0.9**4                       # nod + at 4, 6, 9, 12
    q_none = 0.0
    for r in (1, 1, -1, -1):                 # none at 3, 5, 8, 10
        q_none += ALPHA * (r - q_none)
    assert got[("motion", "ka", "nod")] == pytest.approx(softmax([q_nod, 0.0, q_none])[0])
    assert ("motion", "ka_yes", "nod") not in got  # not split yet
    assert set(out["at_turn"]) == {12}


def test_outcome_table_has_one_row_per_session_in_state_order(short: dict) -> None:
    wide = an.outcome_table(short)
    assert wide.height == 1
    assert wide.columns[:5] == ["file", "participant", "learner", "turns", "at_turn"]
    assert wide.columns[5:9] == ["yo.nod", "yo.shake", "yo.none", "yo.nee"]
    # motion/ka split (frozen, left out), speech/ka did not: ka keeps only its nee.
    assert wide.columns[-7:] == ["ka.nee", "ka_yes.nod", "ka_yes.shake", "ka_yes.none",
                                 "ka_no.nod", "ka_no.shake", "ka_no.none"]


# --------------------------------------------------------------------------- curves


def test_curves_end_a_split_parent_at_its_split(short: dict) -> None:
    c = an.curves(short, blocks=["motion"])
    ka = c.filter((pl.col("state") == "ka") & (pl.col("action") == "nod"))
    assert ka["turn"].to_list() == list(range(1, 15))
    kid = c.filter((pl.col("state") == "ka_yes") & (pl.col("action") == "nod"))
    assert kid["turn"].to_list() == list(range(14, 24))
    assert kid["p"][0] == pytest.approx(ka["p"][-1])  # the child starts as a copy


def test_turns_to_criterion_is_the_first_turn_of_staying_above(short: dict) -> None:
    crit = an.turns_to_criterion(short, threshold=0.6)
    row = crit.filter((pl.col("block") == "speech") & (pl.col("state") == "ne")).row(
        0, named=True)
    # speech/ne: p(nee) = 0.5 after turn 1 (untouched), then nee + at turns 2, 11 and 23
    # give 0.651, 0.766, 0.845: above 0.6 from turn 2 to the end.
    assert p_first([0.1, 0.0]) == pytest.approx(0.651, abs=1e-3)
    assert (row["action"], row["first_turn"], row["criterion_turn"]) == ("nee", 1, 2)
    never = crit.filter((pl.col("block") == "motion") & (pl.col("state") == "yo_no"))
    assert never.is_empty()  # yo never split in motion: no such state
    ka_no = crit.filter((pl.col("block") == "motion") & (pl.col("state") == "ka_no")).row(
        0, named=True)
    assert ka_no["action"] == "shake"


def test_criterion_is_null_when_not_held_to_the_end() -> None:
    df = pl.DataFrame({"file": "f", "participant": "p", "learner": "stepwise", "seq": [1, 2, 3, 4],
                       "turn": [1, 2, 3, 4], "block": "motion", "state": "ka",
                       "action": "nod", "q": 0.0, "p": [0.5, 0.95, 0.97, 0.5]})
    crit = an.turns_to_criterion({"q_values": df})
    assert crit["criterion_turn"].to_list() == [None]
    df2 = df.with_columns(p=pl.Series([0.95, 0.5, 0.95, 0.97]))
    assert an.turns_to_criterion({"q_values": df2})["criterion_turn"].to_list() == [3]


# --------------------------------------------------------------------------- scaffolding


def test_yes_no_walk_of_ka_by_hand(short: dict) -> None:
    w = an.yes_no_walk(short)
    ka = w.filter(pl.col("particle") == "ka")
    assert ka["cum"].to_list() == [1, 2, 3, 4, 5, 6, 7, 8, 7, 6, 5, 4, 3, 2, 1, 0]
    assert ka["turn"].to_list()[7:9] == [12, 13]
    yo = w.filter(pl.col("particle") == "yo")
    assert list(zip(yo["turn"], yo["cum"], yo["reward"], strict=True)) == \
        [(1, 1, 1), (7, 2, 1), (16, 3, 1), (22, 2, -1)]


def test_stages_of_the_short_session_by_hand(short: dict) -> None:
    s = an.stages(short)
    ka = s.filter(pl.col("particle") == "ka")
    assert ka.select("stage", "start_turn", "end_turn", "n", "n_no", "no_ratio").rows() == \
        [(1, 3, 12, 8, 0, 0.0), (2, 13, 21, 8, 8, 1.0)]
    # yo (4 utterances) and ne (3) are shorter than two minimum segments: one stage each.
    assert s.filter(pl.col("particle") == "yo").select("n", "n_no").rows() == [(4, 1)]
    assert s["particle"].to_list() == ["yo", "ne", "ka", "ka"]


def test_tightening_of_the_short_session_by_hand(short: dict) -> None:
    t = an.tightening(short)
    assert t.select("label", "particle", "motion", "speech", "first_plus_turn",
                    "last_plus_turn", "minus_turn", "n_plus", "n_minus").rows() == \
        [("yes", "ka", "none", "nee", 3, 5, 8, 2, 2)]
    assert an.tightening(short, min_plus=3).is_empty()


def test_tightening_counts_each_plus_to_minus_change() -> None:
    s = Stream()
    for t, r in enumerate([1, -1, 1, 1, -1], start=1):
        s.turn(t, "apple", "apple", "ka", "yes", "nod", "none", r)
    got = an.tightening(s.tables("f"))
    assert got.select("first_plus_turn", "last_plus_turn", "minus_turn").rows() == \
        [(1, 1, 2), (3, 4, 5)]


def test_durations_group_sessions_by_answered_turns(short: dict) -> None:
    tabs = concat_tables([short, *other_sessions(), empty_session()])
    d = an.durations(tabs)
    assert dict(zip(d["file"], d["group"], strict=True)) == {
        "short.mcap": "short", "a.mcap": "short", "b.mcap": "short", "empty.mcap": "short"}
    d = an.durations(tabs, short_below=3, long_from=23)
    assert dict(zip(d["file"], d["group"], strict=True)) == {
        "short.mcap": "long", "a.mcap": "middle", "b.mcap": "short", "empty.mcap": "short"}


# --------------------------------------------------------------------------- many sessions


FUNCS = {
    "turns": an.turns, "utterances": an.utterance_table, "durations": an.durations,
    "outcomes": an.outcomes, "outcome_table": an.outcome_table, "curves": an.curves,
    "criterion": an.turns_to_criterion, "walk": an.yes_no_walk, "stages": an.stages,
    "tightening": an.tightening,
}


@pytest.mark.parametrize("name", FUNCS)
def test_many_sessions_give_the_rows_of_each_one(name: str, short: dict) -> None:
    per = [short, *other_sessions(), empty_session(), unrewarded_session()]
    f = FUNCS[name]
    together = f(concat_tables(per))
    alone = an.concat_frames([f(t) for t in per])
    key = [c for c in together.columns if together.schema[c] != pl.Float64]
    assert_frame_equal(together.sort(key, nulls_last=True),
                       alone.select(together.columns).sort(key, nulls_last=True),
                       check_dtypes=False)
    if name == "curves":  # unsorted (documented); each curve in turn order
        curve = ["file", "block", "state", "action"]
        assert together.group_by(curve).agg(pl.col("turn").diff().min() > 0)["turn"].all()
    else:
        assert together["participant"].to_list() == sorted(together["participant"].to_list())
    if name == "utterances":
        assert together["participant"].to_list() == ["p-empty", "p-noreward", "p0", "p1",
                                                     "p2"]


@pytest.mark.parametrize("part_turns", [1, 2, 3, 7, 25, 10**6])
def test_curves_of_a_session_split_into_turn_ranges_are_those_of_one_range(
        part_turns: int) -> None:
    """in_order(part_turns=...): long sessions a turn range at a time (their rows put
    aside by curve), short ones together: exactly the rows, in exactly the order, of the
    whole batch at once (splits and undone rewards across range boundaries included)."""
    from dalog.analysis import batches as by

    per = [short_session().tables("short.mcap"), *other_sessions(), empty_session(),
           short_session_with_undos().tables("undos.mcap"), unrewarded_session()]
    batch = concat_tables(per)
    then = ("block", "state", "action")
    whole = pl.concat(list(by.in_order(an.curves, [batch], then)))
    parts = list(by.in_order(an.curves, [batch], then, part_turns=part_turns))
    assert_frame_equal(pl.concat(parts), whole)
    assert whole.height > 0 and whole["file"].unique(maintain_order=True).to_list() == (
        batch["sessions"].filter(pl.col("file").is_in(whole["file"].implode()))["file"].to_list())
    if part_turns < 23:  # the long sessions a range at a time: a part per curve
        long = whole.filter(pl.col("file").is_in(["short.mcap", "undos.mcap"]))
        assert len(parts) >= long.select("file", *then).n_unique() > 1
    elif part_turns > 100:  # the whole batch at once
        assert len(parts) == 1


@pytest.mark.parametrize("name", FUNCS)
@pytest.mark.parametrize("which", ["empty", "unrewarded", "nothing"])
def test_empty_and_unrewarded_sessions_give_empty_rows(name: str, which: str) -> None:
    tabs = {"empty": empty_session, "unrewarded": unrewarded_session,
            "nothing": dict}[which]()
    out = FUNCS[name](tabs)
    if name in ("utterances", "durations", "outcome_table") and which != "nothing":
        assert out.height == 1
        row = out.row(0, named=True)
        assert row["turns"] == 0
        assert all(v in (0, None, "short") for k, v in row.items()
                   if k not in an.SESSION_KEYS and k != "turns")
    else:
        assert out.is_empty()
    if name in ("turns",):
        assert out.schema == pl.Schema(an.TURN_SCHEMA)
    schemas = {"outcomes": an.OUTCOME_SCHEMA, "curves": an.CURVE_SCHEMA,
               "criterion": an.CRITERION_SCHEMA, "walk": an.WALK_SCHEMA,
               "stages": an.STAGE_SCHEMA, "tightening": an.TIGHTENING_SCHEMA}
    if name in schemas:
        assert out.schema == pl.Schema(schemas[name])


def test_lazy_inputs_give_the_same_tables(short: dict) -> None:
    eager = an.all_tables(short)
    lazy = an.all_tables({k: v.lazy() for k, v in short.items()})
    for k, v in eager.items():
        assert_frame_equal(v, lazy[k])


# --------------------------------------------------------------------------- change points


def brute_force_cost(x: Sequence[int], min_segment: int, penalty: float) -> float:
    n = len(x)
    best = an.segment_cost(x)
    for k in range(1, n // min_segment):
        for cuts in itertools.combinations(range(min_segment, n - min_segment + 1), k):
            bounds = [0, *cuts, n]
            if any(b - a < min_segment for a, b in itertools.pairwise(bounds)):
                continue
            cost = sum(an.segment_cost(x[a:b]) for a, b in itertools.pairwise(bounds))
            best = min(best, cost + penalty * k)
    return best


def fitted_cost(x: Sequence[int], starts: list[int], penalty: float) -> float:
    bounds = [*starts, len(x)]
    return sum(an.segment_cost(x[a:b]) for a, b in itertools.pairwise(bounds)) + \
        penalty * (len(starts) - 1)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.integers(0, 1), min_size=0, max_size=14), st.integers(1, 4),
       st.floats(0.0, 6.0))
def test_change_points_are_the_exact_optimum(x: list[int], min_segment: int,
                                             penalty: float) -> None:
    starts = an.change_points(x, min_segment=min_segment, penalty=penalty)
    if len(x) < 2 * min_segment:
        assert starts == ([0] if x else [])
        return
    assert fitted_cost(x, starts, penalty) == pytest.approx(
        brute_force_cost(x, min_segment, penalty), abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 1), min_size=0, max_size=120), st.integers(1, 12),
       st.one_of(st.none(), st.floats(0.0, 10.0)))
def test_segments_respect_the_minimum_length(x: list[int], min_segment: int,
                                             penalty: float | None) -> None:
    starts = an.change_points(x, min_segment=min_segment, penalty=penalty)
    assert starts == sorted(set(starts)) and (starts[:1] == [0] or not x)
    if len(starts) > 1:
        assert all(b - a >= min_segment
                   for a, b in itertools.pairwise([*starts, len(x)]))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(10, 60), min_size=1, max_size=6), st.integers(0, 1),
       st.integers(1, 5))
def test_clear_jumps_are_recovered_exactly(lengths: list[int], first: int,
                                           min_segment: int) -> None:
    # Pure segments (all Yes / all No, alternating) of at least 10 utterances.
    x = [((first + i) % 2) for i, n in enumerate(lengths) for _ in range(n)]
    expected = [0, *itertools.accumulate(lengths[:-1])]
    assert an.change_points(x, min_segment=min_segment) == expected


@settings(max_examples=50, deadline=None)
@given(st.lists(st.lists(st.integers(0, 1), max_size=60), max_size=8))
def test_a_batch_fits_like_one_sequence_at_a_time(xs: list[list[int]]) -> None:
    batch = an.change_points_batch(xs)
    assert batch == [an.change_points(x) for x in xs]


def test_a_noisy_constant_no_ratio_is_one_stage_under_the_default_penalty() -> None:
    rng = np.random.default_rng(3)
    x = (rng.random(60) < 0.3).astype(int)
    assert an.change_points(x) == [0]
    assert an.change_points(x) == an.change_points(x, penalty=1.5 * math.log(60))
    assert len(an.change_points(x, penalty=0.0)) > 1  # without a penalty it overfits
    assert an.change_points([1] * 40) == [0]
    with pytest.raises(ValueError):
        an.change_points([0, 2, 1] * 5)


# --------------------------------------------------------------------------- markdown


def test_to_markdown_renders_floats_and_nulls() -> None:
    df = pl.DataFrame({"a": ["x|y", None], "p": [0.12345, None]})
    assert an.to_markdown(df) == "| a | p |\n|---|---|\n| x\\|y | 0.123 |\n|  |  |\n"


def test_wide_and_tidy_q_tables_give_the_same_probabilities(short: dict) -> None:
    # Outcomes and criterion read the wide q_snapshot, curves the tidy q_values; each
    # falls back on the other table when its own is missing.
    only_tidy = {k: v for k, v in short.items() if k != "q_snapshot"}
    only_wide = {k: v for k, v in short.items() if k != "q_values"}
    for f in (an.outcomes, an.turns_to_criterion, an.curves, an.outcome_table):
        want = f(short)
        key = [c for c in want.columns if want.schema[c] != pl.Float64]
        for tabs in (only_tidy, only_wide):
            got = f(tabs)
            assert_frame_equal(got.sort(key), want.sort(key), check_column_order=False)


def test_outcome_table_by_state_has_a_row_per_state(short: dict) -> None:
    wide = an.outcome_table(short, by_state=True)
    assert wide.columns[5:] == ["state", "nod", "shake", "none", "nee"]
    assert wide["state"].to_list() == ["yo", "ne", "ka", "ka_yes", "ka_no"]
    row = wide.filter(pl.col("state") == "ka_no").row(0, named=True)
    assert row["nee"] is None and row["shake"] == pytest.approx(
        an.outcome_table(short)["ka_no.shake"][0])


def test_of_learner_keeps_one_learners_sessions(short: dict) -> None:
    tabs = concat_tables([short, *other_sessions()])
    assert an.utterance_table(an.of_learner(tabs, "switching"))["file"].to_list() == \
        ["b.mcap"]


@pytest.mark.parametrize("name", FUNCS)
def test_undone_rewards_do_not_count(name: str, short: dict) -> None:
    # Every analysis of a session whose mis-keyed rewards were undone equals that of the
    # session without them: the undone rewards, their snapshots and split, and the
    # restored snapshots after each Undo are all left out.
    undos = short_session_with_undos()
    assert sum(isinstance(e, ev.Undo) for e, _ in undos.events) == 3
    with_undos = undos.tables("short.mcap")
    assert with_undos["reward"].height == short["reward"].height + 3
    got, want = FUNCS[name](with_undos), FUNCS[name](short)
    if name == "curves":
        key = ["block", "state", "action", "turn"]
        got, want = got.sort(key), want.sort(key)
    assert_frame_equal(got, want)


def test_an_undone_reward_is_not_an_answered_turn() -> None:
    s = Stream()
    s.turn(1, "apple", "apple", "yo", "yes", "nod", "none", 1)
    s.turn(2, "apple", "apple", "ne", "yes", "nod", "nee", None, undone=(-1, None))
    s.end(2)
    tabs = s.tables("u.mcap")
    assert an.turns(tabs)["turn"].to_list() == [1]
    assert an.utterance_table(tabs).select("turns", "ne_yes").row(0) == (1, 0)
    assert set(an.curves(tabs)["turn"]) == {1}
