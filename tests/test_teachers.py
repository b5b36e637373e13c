"""Simulated teachers: determinism, the personas' parameters, rules, persona files."""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import msgspec
import pytest

from dalog.errors import ParameterError
from dalog.lexicon import Parse, parse
from dalog.teachers import (
    Persona,
    Teacher,
    builtin_personas,
    draw,
    load_persona,
    make_teacher,
    persona_names,
    persona_to_json,
    rule_reward,
    with_overrides,
)
from dalog.world import default_world, label

WORLD = default_world()
RESPONSES = [(m, s) for m in ("nod", "shake", "none") for s in ("nee", "none")]


def _stream(t: Teacher, turns: int) -> list[object]:
    out: list[object] = []
    for turn in range(1, turns + 1):
        plan = t.plan(turn)
        out.append(plan)
        out.extend(t.reward(plan, m, s) for m, s in RESPONSES)
    return out


def test_builtin_personas() -> None:
    assert persona_names() == ("yes-only", "no-from-start", "staged", "tightening", "patient")
    for name, persona in builtin_personas().items():
        assert persona.name == name and persona.description


@pytest.mark.parametrize("name", persona_names())
def test_same_seed_same_plans_and_rewards(name: str) -> None:
    turns = load_persona(name).turns
    assert _stream(make_teacher(name, 11), turns) == _stream(make_teacher(name, 11), turns)


@pytest.mark.parametrize("name", persona_names())
def test_different_seeds_differ(name: str) -> None:
    a = [make_teacher(name, 1).plan(t) for t in range(1, 21)]
    b = [make_teacher(name, 2).plan(t) for t in range(1, 21)]
    assert a != b
    assert [p.text for p in a] != [p.text for p in b]


def test_plan_is_a_pure_function_of_the_turn() -> None:
    t = make_teacher("staged", 5)
    forward = [t.plan(i) for i in range(1, 60)]
    backward = [t.plan(i) for i in range(59, 0, -1)][::-1]
    assert forward == backward


def test_draw() -> None:
    values = [draw(3, turn, "x") for turn in range(2000)]
    assert all(0.0 <= v < 1.0 for v in values)
    assert abs(sum(values) / len(values) - 0.5) < 0.03
    assert draw(3, 1, "x") != draw(3, 1, "y") != draw(4, 1, "y")


# --------------------------------------------------------------------------- rules


@pytest.mark.parametrize(("rule", "lab", "particle", "motion", "speech", "value"), [
    ("lenient", "yes", "ka", "nod", "none", 1),
    ("lenient", "yes", "ka", "none", "nee", 1),
    ("lenient", "yes", "ka", "shake", "none", -1),
    ("lenient", "yes", "yo", "none", "none", -1),
    ("lenient", "no", "ka", "shake", "nee", 1),
    ("lenient", "no", "ka", "nod", "none", -1),
    ("motion", "yes", "yo", "nod", "nee", 1),
    ("motion", "yes", "ka", "none", "nee", -1),
    ("motion", "yes", "ne", "none", "nee", 1),
    ("motion", "yes", "ne", "none", "none", -1),
    ("motion", "yes", "ne", "shake", "nee", -1),
    ("motion", "no", "ka", "shake", "nee", 1),
    ("strict", "yes", "ka", "nod", "none", 1),
    ("strict", "yes", "ka", "nod", "nee", -1),
    ("strict", "yes", "ne", "nod", "nee", 1),
    ("strict", "yes", "ne", "nod", "none", -1),
    ("strict", "no", "ka", "shake", "none", 1),
    ("strict", "no", "ne", "shake", "nee", -1),
    ("strict", "no", "ka", "nod", "none", -1),
])
def test_rule_table(rule: str, lab: str, particle: str, motion: str, speech: str,
                    value: int) -> None:
    assert rule_reward(rule, lab, particle, motion, speech) == value  # type: ignore[arg-type]


def test_tightening_changes_the_reward_for_the_same_situation() -> None:
    t = make_teacher("tightening", 4, overrides={"turns": 200})
    plans = [t.plan(turn) for turn in range(1, 201)]
    yes_ka = [p for p in plans if p.label == "yes" and p.particle == "ka"]
    early = [p for p in yes_ka if p.stage == 0]
    late = [p for p in yes_ka if p.stage == len(t.persona.stages) - 1]
    assert early and late
    # Participant S1: no motion with nee to a Yes-question, + early and - later.
    assert {t.reward(p, "none", "nee") for p in early} == {1}
    assert {t.reward(p, "none", "nee") for p in late} == {-1}
    # A response the strict stage still rewards stays rewarded.
    assert {t.reward(p, "nod", "none") for p in early + late} == {1}


def test_patient_never_tightens() -> None:
    t = make_teacher("patient", 4, overrides={"turns": 300})
    rules = {t.persona.stage(turn).reward for turn in range(1, 301)}
    assert len(rules) == 1
    # ... and its one criterion is the one 'tightening' ends with.
    assert rules == {load_persona("tightening").stages[-1].reward}


def test_reward_noise_flips_some_rewards() -> None:
    t = make_teacher("yes-only", 2, overrides={"reward_noise": 0.2, "turns": 500})
    flips = sum(t.reward(t.plan(i), "nod", "none") == -1 for i in range(1, 501))
    assert 60 < flips < 140


# --------------------------------------------------------------------------- statistics


def _within(count: int, n: int, p: float, sigmas: float = 4.5) -> bool:
    sd = math.sqrt(max(n * p * (1 - p), 1e-12))
    return abs(count - n * p) <= sigmas * sd + 1e-9


@pytest.mark.parametrize("name", persona_names())
def test_no_ratios_and_particle_mix_match_parameters(name: str) -> None:
    persona = load_persona(name)
    said: Counter[tuple[int, str]] = Counter()
    nos: Counter[tuple[int, str]] = Counter()
    per_stage: Counter[int] = Counter()
    for seed in range(60):
        t = make_teacher(persona, seed)
        for turn in range(1, persona.turns + 1):
            plan = t.plan(turn)
            said[plan.stage, plan.particle] += 1
            nos[plan.stage, plan.particle] += plan.label == "no"
            per_stage[plan.stage] += 1
    for index, stage in enumerate(persona.stages):
        total_weight = sum(stage.particle_mix.values())
        for particle in WORLD.particles:
            n = said[index, particle]
            share = stage.particle_mix.get(particle, 0.0) / total_weight
            assert _within(n, per_stage[index], share), (index, particle, n)
            ratio = stage.no_ratio.get(particle, 0.0)
            assert _within(nos[index, particle], n, ratio), (index, particle, n)


def test_recognition_error_rates_match_parameters() -> None:
    persona = load_persona("staged")
    counts: Counter[str] = Counter()
    n = 0
    for seed in range(20):
        t = make_teacher(persona, seed)
        for turn in range(1, persona.turns + 1):
            mis = t.plan(turn).misrecognition
            counts[mis.target if mis else "none"] += 1
            n += 1
    assert _within(counts["perception"], n, persona.perception_error)
    assert _within(counts["utterance"], n, (1 - persona.perception_error)
                   * persona.utterance_error)
    for other in ("yes-only", "no-from-start", "tightening", "patient"):
        t = make_teacher(other, 1)
        assert all(t.plan(i).misrecognition is None for i in range(1, 100))


@pytest.mark.parametrize("name", persona_names())
def test_personas_say_only_what_world_and_lexicon_know(name: str) -> None:
    persona = load_persona(name)
    for seed in range(8):
        t = make_teacher(name, seed, overrides={"styles": {"romaji": 1, "kana": 1,
                                                           "english": 1}})
        for turn in range(1, persona.turns + 1):
            plan = t.plan(turn)
            assert plan.object in WORLD.objects
            assert plan.word in WORLD.words and plan.particle in WORLD.particles
            assert plan.label == label(WORLD, plan.object, plan.word)
            assert parse(plan.text) == Parse(word=plan.word, particle=plan.particle)
            lo, hi = persona.latency_seconds
            assert lo <= plan.latency_s <= hi
            lo, hi = persona.turn_seconds
            assert lo <= plan.duration_s <= hi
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


@pytest.mark.parametrize("name", persona_names())
def test_persona_file_equals_builtin(tmp_path: Path, name: str) -> None:
    p = tmp_path / f"{name}.json"
    p.write_bytes(persona_to_json(load_persona(name)))
    assert load_persona(p) == load_persona(name)
    assert load_persona(str(p)) == load_persona(name)
    t1, t2 = make_teacher(p, 3), make_teacher(name, 3)
    assert _stream(t1, 30) == _stream(t2, 30)


def test_overrides() -> None:
    long = load_persona("tightening", {"turns": 300})
    assert long.turns == 300
    assert long.stages == load_persona("tightening").stages
    assert with_overrides(long, {"turns": 94}) == load_persona("tightening")
    with pytest.raises(ParameterError, match="unknown persona field 'turn'"):
        load_persona("patient", {"turn": 3})
    with pytest.raises(ParameterError, match=r"turns"):
        load_persona("patient", {"turns": 0})


def test_unknown_persona_name() -> None:
    with pytest.raises(ParameterError, match="unknown persona 'lazy' \\(known: yes-only"):
        load_persona("lazy")


def _bad(data: dict[str, object], tmp_path: Path) -> str:
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(data))
    with pytest.raises(ParameterError) as info:
        load_persona(p)
    text = str(info.value)
    assert "\n" not in text and str(p) in text
    return text


def _base() -> dict[str, object]:
    out: dict[str, object] = msgspec.to_builtins(load_persona("tightening"))
    return out


@pytest.mark.parametrize(("path", "value", "field"), [
    (["turns"], 0, "$.turns"),
    (["turns"], "many", "$.turns"),
    (["stages", 0, "start"], 2, "stages[0].start"),
    (["stages", 1, "start"], 1, "stages[1].start"),
    (["stages", 0, "reward"], "nice", "$.stages[0].reward"),
    (["stages", 0, "no_ratio", "ka"], 1.5, "field 'stages[0].no_ratio.ka' must be in [0, 1]"),
    (["stages", 0, "particle_mix", "ka"], -1, "field 'stages[0].particle_mix.ka'"),
    (["stages", 0, "no_ratio", "wa"], 0.5, "stages[0].no_ratio"),
    (["stages", 0, "particle_mix"], {"yo": 0.0}, "stages[0].particle_mix"),
    (["styles"], {"braille": 1.0}, "$.styles"),
    (["latency_seconds"], [0.1, 9.0], "latency_seconds"),
    (["turn_seconds"], [6.0, 4.0], "turn_seconds"),
    (["nee_particles"], ["wa"], "nee_particles"),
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


def test_unreadable_persona_files(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="cannot read persona file"):
        load_persona(tmp_path / "missing.json")
    p = tmp_path / "broken.json"
    p.write_text("{")
    with pytest.raises(ParameterError, match=r"broken\.json: not a valid persona"):
        load_persona(p)
    p.write_text("[]")
    with pytest.raises(ParameterError, match=r"broken\.json: not a valid persona"):
        load_persona(p)


def test_persona_is_a_struct() -> None:
    persona = load_persona("patient")
    assert isinstance(persona, Persona)
    assert hash(persona) == hash(load_persona("patient"))
    with pytest.raises(ParameterError, match="seed"):
        make_teacher("patient", -1)
