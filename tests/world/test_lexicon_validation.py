"""A lab's own lexicon file is checked rule by rule, and each refusal is one exact line:
the file, then the field and what is wrong with it (docs/DATA.md, "Lexicon").

Each case breaks one rule of ``validate_lexicon`` on a copy of the default lexicon and
expects the whole message, so a check that looks at the wrong field, joins names wrongly,
drops the file name or lets a half-filled entry through fails here.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec
import pytest

from dalog.errors import WorldError
from dalog.events import World
from dalog.world import default_world
from dalog.world.lexicon import (
    Lexicon,
    Parse,
    default_lexicon,
    load_lexicon,
    parse_lexicon,
    surfaces,
    try_parse,
    validate_lexicon,
)

LEX = default_lexicon()
Data = dict[str, Any]


def _data() -> Data:
    out: Data = json.loads(msgspec.json.encode(LEX))
    return out


def _set(path: str, value: object) -> Callable[[Data], None]:
    def change(d: Data) -> None:
        *keys, last = path.split(".")
        for k in keys:
            d = d[k]
        d[last] = value
    return change


def _drop(path: str) -> Callable[[Data], None]:
    def change(d: Data) -> None:
        *keys, last = path.split(".")
        for k in keys:
            d = d[k]
        del d[last]
    return change


CASES: list[tuple[str, Callable[[Data], None], str]] = [
    ("two words missing, joined", lambda d: [d["words"].pop(w) for w in ("apple", "tasty")],
     "field 'words' lacks apple, tasty of world 'fruits-ja'"),
    ("two unknown particles, joined",
     lambda d: d["particles"].update(wa=d["particles"]["yo"] | {"romaji": ["wa"], "kana": ["わ"]},
                                     zo=d["particles"]["yo"] | {"romaji": ["zo"], "kana": ["ぞ"]}),
     "field 'particles' names wa, zo, unknown to world 'fruits-ja'"),
    ("a word with no forms at all",
     lambda d: d["words"]["apple"].update(romaji=[], kana=[], english=[]),
     "field 'words.apple' has no surface forms"),
    ("a word without romaji", _set("words.apple.romaji", []),
     "field 'words.apple' needs romaji, kana and english forms"),
    ("a word without kana", _set("words.apple.kana", []),
     "field 'words.apple' needs romaji, kana and english forms"),
    ("a word without english", _set("words.apple.english", []),
     "field 'words.apple' needs romaji, kana and english forms"),
    ("a word with only english", lambda d: d["words"]["apple"].update(romaji=[], kana=[]),
     "field 'words.apple' needs romaji, kana and english forms"),
    ("a word with only romaji", lambda d: d["words"]["apple"].update(kana=[], english=[]),
     "field 'words.apple' needs romaji, kana and english forms"),
    ("a word with only kana", lambda d: d["words"]["apple"].update(romaji=[], english=[]),
     "field 'words.apple' needs romaji, kana and english forms"),
    ("a word's empty form", _set("words.banana.kana", ["バナナ", " "]),
     "field 'words.banana' has an empty form ' '"),
    ("a word's empty phrase", _set("words.tasty.english_phrase", " "),
     "field 'words.tasty.english_phrase' is empty"),
    ("a copula's empty form", _set("copulas.da.kana", ["だ", ""]),
     "field 'copulas.da' has an empty form"),
    ("a copula without kana", _set("copulas.desu.kana", []),
     "field 'copulas.desu' needs romaji and kana forms"),
    ("a copula without romaji", _set("copulas.desu.romaji", []),
     "field 'copulas.desu' needs romaji and kana forms"),
    ("two question particles", _set("particles.ne.english_question", True),
     "more than one particle has english_question: ne, ka"),
    ("a particle without kana", _set("particles.ne.kana", []),
     "field 'particles.ne' needs romaji and kana forms"),
    ("a particle without romaji", _set("particles.ne.romaji", []),
     "field 'particles.ne' needs romaji and kana forms"),
    ("a particle's empty form", _set("particles.yo.romaji", ["yo", ""]),
     "field 'particles.yo' has an empty form"),
    ("a form of two particles", _set("particles.ne.romaji", ["ne", "yo"]),
     "form 'yo' belongs to both particles 'yo' and 'ne'"),
    ("an empty English opener", _set("particles.yo.english_openers", ["this is", " "]),
     "field 'particles.yo.english_openers' has an empty form"),
    ("an empty English tag", _set("particles.ne.english_tags", ["right", ""]),
     "field 'particles.ne.english_tags' has an empty form"),
    ("a particle with no copula at all", _set("particles.ka.copulas", []),
     "field 'particles.ka.copulas' is empty (use \"\" for none)"),
    ("a kind without templates", _drop("english_templates.predicate"),
     "field 'english_templates' lacks kind 'predicate'"),
    ("a particle without templates", _drop("english_templates.noun.ne"),
     "field 'english_templates.noun.ne' is empty"),
    ("a particle with an empty template list", _set("english_templates.noun.ne", []),
     "field 'english_templates.noun.ne' is empty"),
    ("a template without a particle's cue", _set("english_templates.noun.yo", ["{w}"]),
     "generated sentence 'An apple' for (apple, yo) does not parse back: no sentence-final "
     "particle in 'An apple'"),
    ("a template that reads as another particle", _set("english_templates.noun.yo", ["is it {w}"]),
     "generated sentence 'Is it an apple' for (apple, yo) does not parse back: reads as "
     "(apple, ka)"),
]


@pytest.mark.parametrize(("change", "message"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_each_rule_refuses_with_its_own_line(tmp_path: Path, change: Callable[[Data], None],
                                             message: str) -> None:
    data = _data()
    change(data)
    path = tmp_path / "lab.json"
    path.write_text(json.dumps(data, ensure_ascii=False), encoding="utf-8")
    with pytest.raises(WorldError) as info:
        load_lexicon(path)
    assert str(info.value) == f"{path}: {message}"


def test_the_default_where_names_a_lexicon_object() -> None:
    lex = msgspec.structs.replace(LEX, words={k: v for k, v in LEX.words.items()
                                              if k != "banana"})
    with pytest.raises(WorldError) as info:
        validate_lexicon(lex)
    assert str(info.value) == "<lexicon>: field 'words' lacks banana of world 'fruits-ja'"


def _small_world() -> World:
    """The default world without banana: a lab that shows only apples."""
    world = default_world()
    return msgspec.structs.replace(world, name="apples", words=("apple", "tasty"))


def _without_banana() -> Lexicon:
    return msgspec.structs.replace(LEX, words={k: v for k, v in LEX.words.items()
                                               if k != "banana"})


def test_a_lexicon_is_checked_against_the_world_it_is_given() -> None:
    # the default lexicon knows banana, which this world does not; a lexicon for it does not
    world = _small_world()
    with pytest.raises(WorldError) as info:
        validate_lexicon(LEX, world, "lab.json")
    assert str(info.value) == "lab.json: field 'words' names banana, unknown to world 'apples'"
    assert validate_lexicon(_without_banana(), world, "lab.json") == _without_banana()
    data = msgspec.json.encode(_without_banana())
    assert parse_lexicon(data, "lab.json", world) == _without_banana()
    with pytest.raises(WorldError, match=r"^lab\.json: field 'words' lacks banana"):
        parse_lexicon(data, "lab.json")  # the default world has banana


def test_load_lexicon_checks_the_default_lexicon_against_a_given_world() -> None:
    with pytest.raises(WorldError) as info:
        load_lexicon(None, _small_world())
    assert str(info.value) == ("dalog/data/lexicon.json: field 'words' names banana, "
                               "unknown to world 'apples'")


def test_a_lab_lexicon_is_compiled_for_itself() -> None:
    """Parsing uses the lexicon it is given (not the default one compiled once): a lab that
    calls the apple 'aka ringo' and asks with 'kai' reads its own forms, and the default
    lexicon does not know them."""
    data = _data()
    data["words"]["apple"]["romaji"] = ["akaringo"]
    data["words"]["apple"]["kana"] = ["赤いりんご"]
    data["words"]["apple"]["english"] = ["red apple"]
    data["words"]["apple"]["english_phrase"] = "a red apple"
    data["particles"]["ka"]["romaji"] = ["kai"]
    data["particles"]["ka"]["kana"] = ["かい"]
    data["copulas"]["da"]["romaji"] = ["dayo"]
    data["particles"]["yo"]["copulas"] = ["da"]
    lab = parse_lexicon(json.dumps(data, ensure_ascii=False).encode(), "lab.json")
    assert try_parse("aka ringo desu kai", lab) == Parse(word="apple", particle="ka")
    assert try_parse("赤いりんごかい", lab) == Parse(word="apple", particle="ka")
    assert try_parse("Is this a red apple", lab) == Parse(word="apple", particle="ka")
    assert try_parse("aka ringo dayo yo", lab) == Parse(word="apple", particle="yo")
    assert try_parse("aka ringo desu kai", LEX) != Parse(word="apple", particle="ka")
    assert surfaces("apple", "ka", "romaji", lab)[0] == "akaringo desu kai"


def test_parse_lexicon_names_a_lexicon_object_by_default() -> None:
    with pytest.raises(WorldError) as info:
        parse_lexicon(b"[]")
    assert str(info.value).startswith("<lexicon>: not a valid lexicon file: ")


def test_load_lexicon_checks_a_file_against_the_world_it_is_given(tmp_path: Path) -> None:
    path = tmp_path / "lab.json"
    path.write_bytes(msgspec.json.encode(_without_banana()))
    assert load_lexicon(path, _small_world()) == _without_banana()
    with pytest.raises(WorldError) as info:
        load_lexicon(path)
    assert str(info.value) == f"{path}: field 'words' lacks banana of world 'fruits-ja'"
