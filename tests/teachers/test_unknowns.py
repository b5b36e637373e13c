"""Declared unknowns: what each kind does to a persona, and one-line refusals of bad
declarations (no range, a range a persona cannot express, an empty space)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import msgspec
import pytest

from dalog.errors import ParameterError
from dalog.teachers.persona import builtin_personas
from dalog.teachers.unknowns import (
    Unknown,
    Unknowns,
    apply,
    builtin_unknowns,
    learner_values,
    load_unknowns,
    validate,
)

P = builtin_personas()
U = builtin_unknowns().by_name()


def test_the_builtin_unknowns_load_and_each_is_shared_by_one_group() -> None:
    table = builtin_unknowns()
    assert len(table.unknowns) >= 20
    for u in table.unknowns:
        if u.kind == "learner":
            continue
        groups = {P[n].group for n in u.personas}
        assert groups == {u.group} and {P[n].experiment for n in u.personas} == {u.experiment}
        assert u.source.strip()


def test_ka_share_sets_the_ka_total_and_keeps_every_no_count() -> None:
    s1 = P["S1"]
    got = apply(s1, {U["e2.long.ka_share"]: 0.6})
    assert got.turns == s1.turns == sum(c.yes + c.no for c in got.counts.values())
    assert got.counts["ka"].yes + got.counts["ka"].no == round(0.6 * 94)
    assert {k: c.no for k, c in got.counts.items()} == {k: c.no for k, c in s1.counts.items()}
    assert abs(got.counts["yo"].yes - got.counts["ne"].yes) <= 1


def test_ka_no_share_moves_ka_utterances_between_yes_and_no() -> None:
    got = apply(P["S9"], {U["e2.long.ka_no_share"]: 0.25})
    ka = P["S9"].counts["ka"]
    assert got.counts["ka"].no == round(0.25 * (ka.yes + ka.no))
    assert got.counts["ka"].yes + got.counts["ka"].no == ka.yes + ka.no


def test_a_reward_rule_drops_the_tightenings_it_already_punishes() -> None:
    s1 = P["S1"]
    rule = Unknown(name="r", experiment=2, kind="reward", group="long", personas=("S1",),
                   choices=("lenient", "strict", "motion-only"), source="test")
    assert s1.reward == "lenient" and len(s1.tightenings) == 4
    strict = apply(s1, {rule: "strict"})
    assert strict.reward == "strict" and strict.tightenings == ()
    only = apply(s1, {rule: "motion-only"})
    assert [t.situation() for t in only.tightenings] == [("yes", "ka", "nod", "nee"),
                                                          ("yes", "yo", "nod", "nee")]


def test_s1s_rule_is_not_unknown_its_documented_tightening_needs_lenient() -> None:
    assert U["e2.long.reward"].personas == ("S9",)
    assert apply(P["S1"], {U["e2.long.reward"]: "strict"}) == P["S1"]


def test_tightening_kinds_keep_the_documented_tightening() -> None:
    s1 = P["S1"]
    doc = s1.tightenings[0]
    got = apply(s1, {U["e2.long.tightening_targets"]: "nee-on-no",
                     U["e2.long.tightening_after"]: 5})
    assert got.tightenings[0] == doc  # documented: + three times, then -
    assert [t.situation() for t in got.tightenings[1:]] == [
        ("no", "ka", "shake", "nee"), ("no", "yo", "shake", "nee"), ("no", "ne", "shake", "nee")]
    assert [t.after for t in got.tightenings[1:]] == [5, 5, 5]
    # a participant with no documented tightening: all of its tightenings move
    s3 = apply(P["S3"], {U["e2.middle.tightening_after"]: 2})
    assert [t.after for t in s3.tightenings] == [2]


def test_phase_kinds_move_the_early_stage() -> None:
    s1 = apply(P["S1"], {U["e2.long.early_no_weight"]: 0.1, U["e2.long.early_until"]: 0.5})
    assert [(ph.at, ph.no_weight) for ph in s1.phases] == [(0.0, 0.1), (0.5, 1.0)]


def test_unset_and_learner_unknowns_leave_the_persona_alone() -> None:
    assert apply(P["S1"], {U["e2.long.ka_share"]: None}) == P["S1"]
    assert apply(P["S1"], {U["e2.split_threshold"]: 0.7}) == P["S1"]
    assert apply(P["S2"], {U["e2.long.ka_share"]: 0.5}) == P["S2"]  # not its group
    assert learner_values({U["e2.split_threshold"]: 0.7, U["e1.q_init"]: 0.2}, 2) == {
        "split_threshold": 0.7}


def _table(**changes: Any) -> Unknowns:
    base = {"name": "x", "experiment": 2, "kind": "ka_share", "group": "middle",
            "personas": ["S3"], "range": [0.3, 0.6], "source": "test"}
    base.update(changes)
    base = {k: v for k, v in base.items() if v is not None}
    return msgspec.convert({"about": "t", "unknowns": [base]}, type=Unknowns)


@pytest.mark.parametrize(("changes", "message"), [
    ({"range": None}, "field 'range' is missing"),
    ({"range": [0.6, 0.3]}, "an empty search space"),
    ({"range": [0.05, 0.6], "personas": ["S12"]}, "outside what persona 'S12' can express"),
    ({"range": [0.3, 1.2]}, "outside what persona 'S3' can express"),
    ({"kind": "reward", "range": None, "choices": ["lenient", "nice"]},
     "no reward rule 'nice'"),
    ({"kind": "tightening_targets", "range": None, "choices": []}, "empty search space"),
    ({"kind": "tightening_after", "range": [1.5, 4], "integer": True}, "fractional end"),
    ({"personas": ["S1"]}, "not of experiment 2, group 'middle'"),
    ({"personas": ["S99"]}, "unknown persona 'S99'"),
    ({"personas": []}, "field 'personas' is empty"),
    ({"kind": "early_no_weight", "range": [0, 1]}, "has a single phase"),
    ({"kind": "learner", "param": "speed", "personas": []}, "names no parameter"),
    ({"kind": "learner", "param": "split_threshold", "range": [0.5, 1.5], "personas": []},
     "refuses"),
    ({"source": " "}, "field 'source' is empty"),
])
def test_a_bad_declaration_is_one_line_naming_the_unknown_and_field(
        changes: dict[str, Any], message: str) -> None:
    with pytest.raises(ParameterError) as info:
        validate(_table(**changes), "u.json")
    text = str(info.value)
    assert text.startswith("u.json: unknown 'x': field '") and "\n" not in text
    assert message in text, text


def test_a_file_is_read_and_refused_with_its_path(tmp_path: Path) -> None:
    good = tmp_path / "u.json"
    good.write_text(json.dumps({"about": "t", "unknowns": [
        {"name": "e2.ka", "experiment": 2, "kind": "ka_share", "group": "long",
         "personas": ["S1", "S9"], "range": [0.2, 0.7], "source": "test"}]}))
    assert [u.name for u in load_unknowns(good).unknowns] == ["e2.ka"]
    bad = tmp_path / "bad.json"
    bad.write_text('{"about": "t", "unknowns": [{"name": "y"}]}')
    with pytest.raises(ParameterError, match=r"bad\.json: not a valid unknowns file"):
        load_unknowns(bad)
    with pytest.raises(ParameterError, match="cannot read unknowns file"):
        load_unknowns(tmp_path / "missing.json")


@pytest.mark.parametrize(("entry", "field", "why"), [
    ({"range": None}, "range", "is missing (give a range [lo, hi] or choices)"),
    ({"range": [0.0, 0.8]}, "range", "is outside what persona 'S1' can express"),
    ({"range": [0.5, 0.5]}, "range", "[0.5, 0.5] is empty or not finite: an empty search "
                                     "space"),
])
def test_the_cli_refuses_a_bad_unknowns_file_in_one_line(
        tmp_path: Path, entry: dict[str, Any], field: str, why: str) -> None:
    """No range, a range the persona cannot express (S1 holds 15 No-utterances with ka:
    no ka share below 15/94), an empty space: one line naming the field, exit 1."""
    bad = tmp_path / "u.json"
    declared = {"name": "e2.ka", "experiment": 2, "kind": "ka_share", "group": "long",
                "personas": ["S1"], "range": [0.2, 0.7], "source": "test", **entry}
    bad.write_text(json.dumps({"about": "t", "unknowns": [
        {k: v for k, v in declared.items() if v is not None}]}))
    proc = subprocess.run([sys.executable, "-m", "dalog", "fit", "--unknowns", str(bad),
                           "--trials", "1", "--seeds", "1"], capture_output=True, text=True,
                          env={**os.environ, "CI": "1"}, timeout=300)
    assert proc.returncode == 2
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith(f"dalog: error: {bad}: unknown 'e2.ka': field '{field}' {why}"), line


def test_an_unknown_is_hashable_by_name() -> None:
    u = Unknown(name="a", experiment=1, kind="learner", param="q_init", range=(0, 1),
                source="s")
    assert {u: 1}[u] == 1 and u.edge(0.0) == "low" and u.edge(0.5) is None
    assert u.edge(0.99) == "high"
