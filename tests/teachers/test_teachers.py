"""Simulated teachers: the paper's participants as personas, schedules, rules, tightening,
persona files and their validation."""

from __future__ import annotations

import json
import math
from collections import Counter
from importlib import resources
from pathlib import Path

import msgspec
import pytest

from dalog.errors import ParameterError
from dalog.teachers import (
    RULES,
    Persona,
    Teacher,
    aliases,
    builtin_personas,
    draw,
    judge,
    load_persona,
    make_teacher,
    participant_names,
    persona_names,
    persona_to_json,
    rule_reward,
    scaled_counts,
    with_overrides,
)
from dalog.world import default_world, label
from dalog.world.lexicon import Parse, parse

WORLD = default_world()
RESPONSES = [(m, s) for m in ("nod", "shake", "none") for s in ("nee", "none")]

#: Table I of the paper, copied by hand (total; yo Yes, No; ne Yes, No; ka Yes, No).
TABLE_I = {
    "P1": (195, 49, 15, 32, 18, 34, 47), "P2": (148, 16, 5, 55, 35, 22, 15),
    "P3": (164, 29, 21, 48, 35, 16, 15), "P4": (27, 4, 3, 7, 2, 6, 5),
    "P5": (21, 6, 0, 7, 3, 3, 2), "P6": (53, 5, 1, 18, 12, 11, 6),
    "P7": (158, 13, 3, 75, 47, 11, 9), "P8": (195, 50, 8, 42, 32, 34, 29),
    "P9": (100, 26, 16, 20, 14, 15, 9), "P10": (115, 23, 0, 38, 3, 32, 19),
    "P11": (11, 3, 0, 4, 0, 2, 2), "P12": (55, 11, 0, 21, 0, 11, 12),
    "P13": (42, 10, 0, 16, 0, 15, 1), "P14": (33, 13, 0, 11, 0, 9, 0),
}


def _said(t: Teacher) -> Counter[tuple[str, str]]:
    return Counter((p.particle, p.label) for p in (t.plan(i) for i in
                                                   range(1, t.persona.turns + 1)))


def _stream(t: Teacher, turns: int) -> list[object]:
    out: list[object] = []
    for turn in range(1, turns + 1):
        plan = t.plan(turn)
        out.append(plan)
        out.extend(t.reward(plan, m, s, t.initial_state()) for m, s in RESPONSES)
    return out


# --------------------------------------------------------------------------- the paper's


def test_every_participant_of_both_experiments_is_a_persona() -> None:
    assert participant_names(1) == tuple(f"P{i}" for i in range(1, 15))
    assert participant_names(2) == tuple(f"S{i}" for i in range(1, 13))
    assert persona_names() == participant_names() + tuple(aliases())
    assert aliases() == {"yes-only": "S2", "no-from-start": "S5", "staged": "P2",
                         "tightening": "S1", "patient": "S9"}
    for name, persona in builtin_personas().items():
        assert persona.name == name and persona.description


@pytest.mark.parametrize("name", list(TABLE_I))
@pytest.mark.parametrize("seed", [0, 7, 2**40 + 3])
def test_a_simulated_experiment_1_session_has_exactly_table_I_counts(name: str,
                                                                      seed: int) -> None:
    total, *cells = TABLE_I[name]
    t = make_teacher(name, seed)
    assert t.persona.turns == total
    said = _said(t)
    want = dict(zip([(p, lab) for p in ("yo", "ne", "ka") for lab in ("yes", "no")], cells,
                    strict=True))
    assert {k: said.get(k, 0) for k in want} == want
    assert sum(said.values()) == total


def test_experiment_1_groups_and_table_ii_are_the_papers() -> None:
    per = builtin_personas()
    long = {n for n in participant_names(1) if per[n].group == "long"}
    assert long == {"P1", "P2", "P3", "P7", "P8", "P9", "P10"}
    assert per["P2"].paper == {"yo memorize": 0.133, "yo none": 0.945, "ne recall": 0.996,
                               "ne nee": 0.004, "ka recall": 0.999, "ka none": 0.999}
    assert per["P14"].paper["ka recall"] == 0.024 and per["P6"].paper["yo none"] == 0.099
    assert all(len(per[n].paper) == 6 for n in participant_names(1))


def test_long_group_sessions_are_yes_only_first_and_no_dense_in_the_middle() -> None:
    """Fig. 3 / Sec. II-C: Yes-utterances only at first (P2: the first No-utterance with ne
    at utterance 44), many No-utterances in the middle, Yes-dominant again at the end."""
    middle = last = 0.0
    for seed in range(10):
        plans = [make_teacher("P2", seed).plan(i) for i in range(1, 149)]
        assert all(p.label == "yes" for p in plans[:43])
        middle += sum(p.label == "no" for p in plans[43:111]) / 68 / 10
        last += sum(p.label == "no" for p in plans[111:]) / 37 / 10
    assert middle > last + 0.1 and 0 < last < 0.5


def test_short_group_gives_no_utterances_from_the_beginning() -> None:
    """Sec. II-C: the short group did not stage its No-utterances."""
    early = late = 0
    for seed in range(40):
        t = make_teacher("P12", seed)
        plans = [t.plan(i) for i in range(1, 56)]
        early += sum(p.label == "no" for p in plans[:27])
        late += sum(p.label == "no" for p in plans[27:])
    assert early + late == 40 * 12
    assert abs(early - late) < 0.2 * (early + late)


def test_experiment_2_groups_are_the_papers() -> None:
    per = builtin_personas()
    groups = {g: {n for n in participant_names(2) if per[n].group == g}
              for g in ("short", "middle", "long")}
    assert groups == {"short": {"S2", "S6", "S7", "S8", "S11"},
                      "middle": {"S3", "S4", "S5", "S10", "S12"}, "long": {"S1", "S9"}}
    assert all(per[n].turns < 22 for n in groups["short"])
    assert all(32 <= per[n].turns <= 68 for n in groups["middle"])
    assert (per["S1"].turns, per["S9"].turns, per["S12"].turns) == (94, 105, 68)
    assert per["S12"].no_total() == 16  # the most of the middle group (Sec. III-D-2)
    assert all(per[n].no_total() < 16 for n in groups["middle"] - {"S12"})
    assert sorted(per[n].no_total() for n in groups["short"]) == [0, 0, 0, 0, 1]
    tightened = {n for n in participant_names(2) if per[n].tightenings}
    assert tightened == {"S1", "S3", "S4", "S7", "S11"}  # Sec. III-C
    assert len(per["S1"].tightenings) == 4


def test_every_builtin_field_names_its_source() -> None:
    folder = resources.files("dalog").joinpath("data", "personas")
    for f in folder.iterdir():
        if f.name == "aliases.json":
            continue
        data = json.loads(f.read_text())
        missing = set(data) - {"name", "description", "sources"} - set(data["sources"])
        assert not missing, (f.name, missing)
        for value in data["sources"].values():
            assert value.strip()


def test_a_builtin_without_a_source_is_refused() -> None:
    from dalog.teachers.persona import _check_sources

    with pytest.raises(ParameterError, match=r"x.json: field 'phases' names no source"):
        _check_sources({"name": "X", "phases": [], "sources": {}}, "x.json")


# --------------------------------------------------------------------------- rules


@pytest.mark.parametrize(("rule", "lab", "particle", "motion", "speech", "value"), [
    ("lenient", "yes", "ka", "nod", "nee", 1),
    ("lenient", "yes", "ka", "none", "nee", 1),
    ("lenient", "yes", "yo", "none", "nee", 1),
    ("lenient", "yes", "ka", "shake", "nee", -1),
    ("lenient", "yes", "yo", "none", "none", -1),
    ("lenient", "no", "ka", "shake", "nee", 1),
    ("lenient", "no", "ka", "nod", "none", -1),
    ("motion", "yes", "yo", "nod", "nee", 1),
    ("motion", "yes", "ka", "none", "nee", -1),
    ("motion", "yes", "ne", "none", "nee", 1),
    ("motion", "yes", "ne", "shake", "nee", -1),
    ("motion", "no", "ka", "shake", "nee", 1),
    ("motion-only", "yes", "ne", "none", "nee", -1),
    ("motion-only", "yes", "ne", "nod", "nee", 1),
    ("motion-only", "no", "yo", "shake", "nee", 1),
    ("strict", "yes", "ka", "nod", "none", 1),
    ("strict", "yes", "ka", "nod", "nee", -1),
    ("strict", "yes", "ne", "nod", "nee", 1),
    ("strict", "yes", "ne", "nod", "none", -1),
    ("strict", "no", "ka", "shake", "none", 1),
    ("strict", "no", "ne", "shake", "nee", -1),
])
def test_rule_table(rule: str, lab: str, particle: str, motion: str, speech: str,
                    value: int) -> None:
    assert rule_reward(rule, lab, particle, motion, speech) == value  # type: ignore[arg-type]


def test_no_rule_rewards_a_shake_to_a_yes_utterance_or_a_nod_to_a_no_utterance() -> None:
    for rule in RULES:
        for particle in WORLD.particles:
            for speech in ("nee", "none"):
                assert rule_reward(rule, "yes", particle, "shake", speech) == -1
                assert rule_reward(rule, "no", particle, "nod", speech) == -1


# --------------------------------------------------------------------------- tightening


def test_tightening_follows_the_robot_and_is_per_situation() -> None:
    """Sec. III-C (S1): a Yes-question answered with no motion and nee, + three times,
    then -; every other response keeps its reward; each situation counts on its own."""
    s1 = load_persona("S1")
    state = (0,) * len(s1.tightenings)
    got = []
    for _ in range(6):
        value, state, _ = judge(s1, state, "yes", "ka", "none", "nee")
        got.append(value)
        other, state, _ = judge(s1, state, "yes", "ka", "nod", "none")
        assert other == 1
    assert got == [1, 1, 1, -1, -1, -1]
    # the second situation has not been shown yet: still rewarded
    value, state, k = judge(s1, state, "yes", "yo", "none", "nee")
    assert value == 1 and k is None
    tightened = 0
    for situation in [(m, sp, p) for p in ("yo", "ka") for m, sp in (("none", "nee"),
                                                                    ("nod", "nee"))]:
        state = (0,) * 4
        for _ in range(3):
            assert judge(s1, state, "yes", situation[2], *situation[:2])[0] == 1
            state = judge(s1, state, "yes", situation[2], *situation[:2])[1]
        tightened += judge(s1, state, "yes", situation[2], *situation[:2])[0] == -1
    assert tightened == 4


def test_after_zero_is_the_final_criterion_from_the_start() -> None:
    s1 = load_persona("S1")
    never = msgspec.structs.replace(s1, tightenings=tuple(
        msgspec.structs.replace(t, after=0) for t in s1.tightenings))
    assert judge(never, (0,) * 4, "yes", "ka", "none", "nee")[0] == -1


def test_a_tightening_of_a_punished_response_is_refused(tmp_path: Path) -> None:
    data = msgspec.to_builtins(load_persona("S9"))
    data["tightenings"] = [{"label": "yes", "particle": "ka", "motion": "none",
                            "speech": "nee", "after": 3}]
    assert "tightenings[0]" in _bad(data, tmp_path)


# --------------------------------------------------------------------------- determinism


@pytest.mark.parametrize("name", ["P2", "P11", "S1", "S12", "yes-only"])
def test_same_seed_same_plans_and_rewards(name: str) -> None:
    turns = load_persona(name).turns
    assert _stream(make_teacher(name, 11), turns) == _stream(make_teacher(name, 11), turns)


@pytest.mark.parametrize("name", ["P2", "S1", "S12"])
def test_different_seeds_differ(name: str) -> None:
    a = [make_teacher(name, 1).plan(t) for t in range(1, 21)]
    b = [make_teacher(name, 2).plan(t) for t in range(1, 21)]
    assert a != b
    assert [p.text for p in a] != [p.text for p in b]


def test_plan_is_a_pure_function_of_the_turn() -> None:
    t = make_teacher("staged", 5)
    forward = [t.plan(i) for i in range(1, 60)]
    backward = [make_teacher("staged", 5).plan(i) for i in range(59, 0, -1)][::-1]
    assert forward == backward


def test_draw() -> None:
    values = [draw(3, turn, "x") for turn in range(2000)]
    assert all(0.0 <= v < 1.0 for v in values)
    assert abs(sum(values) / len(values) - 0.5) < 0.03
    assert draw(3, 1, "x") != draw(3, 1, "y") != draw(4, 1, "y")


def test_reward_noise_flips_some_rewards() -> None:
    t = make_teacher("yes-only", 2, overrides={"reward_noise": 0.2, "turns": 500})
    flips = sum(t.reward(t.plan(i), "nod", "none", t.initial_state())[0] == -1
                for i in range(1, 501))
    assert 60 < flips < 140


def _within(count: int, n: int, p: float, sigmas: float = 4.5) -> bool:
    sd = math.sqrt(max(n * p * (1 - p), 1e-12))
    return abs(count - n * p) <= sigmas * sd + 1e-9


def test_recognition_error_rates_match_parameters() -> None:
    persona = load_persona("P1")
    counts: Counter[str] = Counter()
    n = 0
    for seed in range(10):
        t = make_teacher(persona, seed)
        for turn in range(1, persona.turns + 1):
            mis = t.plan(turn).misrecognition
            counts[mis.target if mis else "none"] += 1
            n += 1
    assert _within(counts["perception"], n, persona.perception_error)
    assert _within(counts["utterance"], n, (1 - persona.perception_error)
                   * persona.utterance_error)
    t = make_teacher("S1", 1)
    assert all(t.plan(i).misrecognition is None for i in range(1, 95))


@pytest.mark.parametrize("name", ["P4", "P9", "S1", "S6", "S12"])
def test_personas_say_only_what_world_and_lexicon_know(name: str) -> None:
    persona = load_persona(name)
    for seed in range(4):
        t = make_teacher(name, seed, overrides={"styles": {"romaji": 1, "kana": 1,
                                                           "english": 1}})
        for turn in range(1, persona.turns + 1):
            plan = t.plan(turn)
            assert plan.label == label(WORLD, plan.object, plan.word)
            assert parse(plan.text) == Parse(word=plan.word, particle=plan.particle)
            assert persona.latency_seconds[0] <= plan.latency_s <= persona.latency_seconds[1]
            assert persona.turn_seconds[0] <= plan.duration_s <= persona.turn_seconds[1]
            mis = plan.misrecognition
            if mis is not None:
                assert parse(mis.text) == Parse(word=mis.word, particle=mis.particle)
                assert mis.label == label(WORLD, mis.object, mis.word)
                if mis.target == "perception":
                    assert mis.object != plan.object and mis.text == plan.text
                else:
                    assert mis.object == plan.object
                    assert (mis.word == plan.word) != (mis.particle == plan.particle)


# --------------------------------------------------------------------------- files


@pytest.mark.parametrize("name", ["P2", "S1"])
def test_persona_file_equals_builtin(tmp_path: Path, name: str) -> None:
    p = tmp_path / f"{name}.json"
    p.write_bytes(persona_to_json(load_persona(name)))
    assert load_persona(p) == load_persona(name)
    assert _stream(make_teacher(p, 3), 30) == _stream(make_teacher(name, 3), 30)


def test_turns_override_scales_the_counts() -> None:
    long = load_persona("tightening", {"turns": 300})
    assert long.turns == 300 and sum(c.yes + c.no for c in long.counts.values()) == 300
    s1 = load_persona("S1")
    for p, c in long.counts.items():
        assert abs(c.no - s1.counts[p].no * 300 / 94) <= 1
    assert scaled_counts(s1, 94) == s1.counts
    assert with_overrides(long, {"turns": 94}).counts == s1.counts
    assert _said(make_teacher("P2", 1, overrides={"turns": 296})) == Counter(
        {(p, lab): 2 * n for (p, lab), n in _said(make_teacher("P2", 1)).items()})


def test_unknown_persona_name() -> None:
    with pytest.raises(ParameterError, match=r"unknown persona 'P15' \(known: P1, P2"):
        load_persona("P15")


def _bad(data: dict[str, object], tmp_path: Path) -> str:
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(data))
    with pytest.raises(ParameterError) as info:
        load_persona(p)
    text = str(info.value)
    assert "\n" not in text and str(p) in text
    return text


def _base() -> dict[str, object]:
    out: dict[str, object] = msgspec.to_builtins(load_persona("S1"))
    return out


@pytest.mark.parametrize(("path", "value", "field"), [
    (["turns"], 0, "$.turns"),
    (["turns"], 1e30, "$.turns"),
    (["turns"], 10**20, "$.turns"),
    (["turns"], 95, "field 'counts' sum to 94 utterances, but 'turns' is 95"),
    (["counts", "ka", "no"], 14, "field 'counts' sum to 93"),
    (["counts", "wa"], {"yes": 1, "no": 0}, "counts.wa"),
    (["counts", "ka", "maybe"], 1, "unknown field `maybe` - at `$.counts"),
    (["phases", 0, "at"], 0.5, "phases[0].at"),
    (["phases", 1, "at"], 1.0, "$.phases[1].at"),
    (["phases", 1, "no_weight"], -1, "$.phases[1].no_weight"),
    (["reward"], "nice", "$.reward"),
    (["tightenings", 0, "particle"], "wa", "tightenings[0].particle"),
    (["tightenings", 1, "particle"], "ka", "tightenings[1]"),
    (["styles"], {"braille": 1.0}, "$.styles"),
    (["latency_seconds"], [0.1, 9.0], "latency_seconds"),
    (["turn_seconds"], [6.0, 4.0], "turn_seconds"),
    (["nee_particles"], ["wa"], "nee_particles"),
    (["paper"], {"yo nod": 0.5}, "paper.yo nod"),
    (["colour"], "red", "colour"),
])
def test_bad_persona_file(tmp_path: Path, path: list[object], value: object,
                          field: str) -> None:
    data = _base()
    target: object = data
    for key in path[:-1]:
        target = target[key]  # type: ignore[index]
    target[path[-1]] = value  # type: ignore[index]
    assert field in _bad(data, tmp_path)


def test_a_missing_field_is_named(tmp_path: Path) -> None:
    for fld in ("turns", "counts", "reward"):
        data = _base()
        del data[fld]
        assert f"missing required field `{fld}`" in _bad(data, tmp_path)


def test_unreadable_persona_files(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="cannot read persona file"):
        load_persona(tmp_path / "missing.json")
    p = tmp_path / "broken.json"
    p.write_text("{")
    with pytest.raises(ParameterError, match=r"broken\.json: not a valid persona"):
        load_persona(p)


def test_persona_is_a_struct() -> None:
    persona = load_persona("patient")
    assert isinstance(persona, Persona) and persona.name == "S9"
    assert hash(persona) == hash(load_persona("S9"))
    with pytest.raises(ParameterError, match="seed"):
        make_teacher("patient", -1)
