"""The lexicon and the utterance parser."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dalog.errors import DalogError, ParseError, WorldError
from dalog.world import default_world
from dalog.world.lexicon import (
    STYLES,
    Parse,
    ParseFailure,
    default_lexicon,
    load_lexicon,
    parse,
    surface,
    surfaces,
    try_parse,
)

LEX = default_lexicon()
WORLD = default_world()
COMBOS = [(w, p) for w in WORLD.words for p in WORLD.particles]
PUNCTUATION = ["", ".", "!", "?", "。", "！", "？", "～", "ー", "!!", " ?"]


def _japanese_variants(word: str, particle: str) -> list[str]:
    """Every word form x copula form (incl. none) x particle form x spacing."""
    wf, pf = LEX.words[word], LEX.particles[particle]
    words = [*wf.romaji, *wf.kana, *wf.english]
    copulas = ["", *(f for c in LEX.copulas.values() for f in (*c.romaji, *c.kana))]
    particles = [*pf.romaji, *pf.kana]
    out = []
    for w, c, p in itertools.product(words, copulas, particles):
        parts = [x for x in (w, c, p) if x]
        out.append(" ".join(parts))
        out.append("".join(parts))
        out.append("".join(parts).replace(" ", ""))
        if c:
            out.append(f"{w}{c} {p}")
    return out


# --------------------------------------------------------------------------- coverage


def test_every_world_word_and_particle_has_surface_forms() -> None:
    for word in WORLD.words:
        forms = LEX.words[word]
        assert forms.romaji and forms.kana and forms.english
    for particle in WORLD.particles:
        forms_p = LEX.particles[particle]
        assert forms_p.romaji and forms_p.kana
    assert set(LEX.words) == set(WORLD.words)
    assert set(LEX.particles) == set(WORLD.particles)


@pytest.mark.parametrize(("word", "particle"), COMBOS)
def test_every_listed_japanese_form_parses_to_itself(word: str, particle: str) -> None:
    expected = Parse(word=word, particle=particle)
    for text in _japanese_variants(word, particle):
        assert parse(text) == expected, text
        assert parse(text.upper()) == expected, text


@pytest.mark.parametrize(("word", "particle"), COMBOS)
def test_every_generated_surface_parses_to_itself(word: str, particle: str) -> None:
    expected = Parse(word=word, particle=particle)
    for style in STYLES:
        texts = surfaces(word, particle, style)
        assert texts, style
        for text in texts:
            assert parse(text) == expected, text


@settings(max_examples=300, deadline=None)
@given(combo=st.sampled_from(COMBOS), style=st.sampled_from(STYLES),
       variant=st.integers(0, 50), punct=st.sampled_from(PUNCTUATION),
       upper=st.booleans(), pad=st.sampled_from(["", " ", "  ", "\u3000"]))
def test_surface_with_noise_parses_back(combo: tuple[str, str], style: str, variant: int,
                                        punct: str, upper: bool, pad: str) -> None:
    word, particle = combo
    text = surface(word, particle, style, variant)  # type: ignore[arg-type]
    if style == "english" and particle != "ka":
        punct = punct.replace("?", "").replace("？", "")  # '?' is a ka cue in English
    text = f"{pad}{text}{punct}{pad}"
    if upper:
        text = text.upper()
    assert parse(text) == Parse(word=word, particle=particle)


@settings(max_examples=500, deadline=None)
@given(st.text())
def test_random_text_never_crashes(text: str) -> None:
    result = try_parse(text)
    assert isinstance(result, Parse | ParseFailure)
    if isinstance(result, ParseFailure):
        assert result.reason and "\n" not in result.reason
        with pytest.raises(ParseError):
            parse(text)
    else:
        assert result.word in WORLD.words and result.particle in WORLD.particles


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(["ringo", "da", "yo", "ka", "banana", "ne", "desu", "です",
                                 "か", "is", "this", "an", "?", ",", "right", "oishi", "sou",
                                 "tasty", "it", "looks", "x"]), max_size=7),
       st.sampled_from(["", " "]))
def test_near_miss_texts_never_crash(parts: list[str], sep: str) -> None:
    result = try_parse(sep.join(parts))
    assert isinstance(result, Parse | ParseFailure)


# --------------------------------------------------------------------------- examples


@pytest.mark.parametrize(("text", "word", "particle"), [
    ("ringo da yo", "apple", "yo"),
    ("ringodayo", "apple", "yo"),
    ("Ringo Da Yo!", "apple", "yo"),
    ("りんごだよ", "apple", "yo"),
    ("林檎だよ～", "apple", "yo"),
    ("ｒｉｎｇｏ　ダ　ヨ！", "apple", "yo"),
    ("banana desu ka?", "banana", "ka"),
    ("バナナですか？", "banana", "ka"),
    ("ばななか", "banana", "ka"),
    ("oishi sou da ne", "tasty", "ne"),
    ("oishisoudane", "tasty", "ne"),
    ("美味しそうだねー", "tasty", "ne"),
    ("ringo yo", "apple", "yo"),
    ("apple da yo", "apple", "yo"),
    ("This is an apple.", "apple", "yo"),
    ("it's a banana", "banana", "yo"),
    ("is this an apple?", "apple", "ka"),
    ("Is this a banana", "banana", "ka"),
    ("this is an apple?", "apple", "ka"),
    ("banana?", "banana", "ka"),
    ("it looks tasty, isn't it", "tasty", "ne"),
    ("It looks tasty, isn’t it?", "tasty", "ne"),
    ("an apple, right?", "apple", "ne"),
    ("does it look tasty?", "tasty", "ka"),
    ("it looks tasty", "tasty", "yo"),
])
def test_examples(text: str, word: str, particle: str) -> None:
    assert parse(text) == Parse(word=word, particle=particle)


@pytest.mark.parametrize(("text", "reason"), [
    ("", "empty utterance"),
    ("  。!? ", "empty utterance"),
    ("xyz", "unknown content word in 'xyz'"),
    ("mikan da yo", "unknown content word in 'mikan da yo'"),
    ("ringo da", "no sentence-final particle in 'ringo da'"),
    ("ringo", "no sentence-final particle in 'ringo'"),
    ("an apple", "no sentence-final particle in 'an apple'"),
    ("ringo da wa", "unknown sentence-final particle 'wa' in 'ringo da wa'"),
    ("ringo banana da yo", "several content words (apple, banana) in 'ringo banana da yo'"),
    ("this is an apple pie", "unexpected words 'pie' in 'this is an apple pie'"),
    # English names both words (the Japanese grammar finds none at the start)
    ("apple banana", "several content words (apple, banana) in 'apple banana'"),
    # the shortest leftover over every place the word stands, spaced as typed
    ("x apple a apple", "unexpected words 'x apple' in 'x apple a apple'"),
    ("big red apple", "unexpected words 'big red' in 'big red apple'"),
    # a recognised tag is not a leftover; the unknown opener is
    ("green apple right", "unexpected words 'green' in 'green apple right'"),
    # both grammars reach a content word: the Japanese reason is given on a tie
    ("ringo apple", "unknown sentence-final particle 'apple' in 'ringo apple'"),
    # a reason shows up to 60 characters of the text, on one line, then cuts with ...
    ("ringo " + "x" * 54, "unknown sentence-final particle '" + "x" * 54 + "' in 'ringo "
     + "x" * 54 + "'"),
    ("ringo\n" + "x" * 55, "unknown sentence-final particle '" + "x" * 55 + "' in 'ringo "
     + "x" * 51 + "...'"),
])
def test_clear_reasons(text: str, reason: str) -> None:
    with pytest.raises(ParseError) as info:
        parse(text)
    assert str(info.value) == reason
    assert try_parse(text) == ParseFailure(reason=reason)


def test_parse_error_is_a_dalog_error_and_one_line() -> None:
    with pytest.raises(DalogError) as info:
        parse("ringo\nda")
    assert "\n" not in str(info.value)


def test_ambiguous_reading_is_reported(tmp_path: Path) -> None:
    data = json.loads(msgspec.json.encode(LEX))
    # A (careless) lab lexicon where "ringoda" is a banana: "ringo da yo" reads two ways.
    data["words"]["banana"]["romaji"].append("ringoda")
    lex = msgspec.json.decode(json.dumps(data).encode(), type=type(LEX))
    result = try_parse("ringo da yo", lex)
    assert result == ParseFailure(
        reason="ambiguous utterance 'ringo da yo': reads as (apple, yo), (banana, yo)")


# --------------------------------------------------------------------------- surface


def test_surface_defaults() -> None:
    assert surface("apple", "yo") == "ringo da yo"
    assert surface("banana", "ka") == "banana desu ka"
    assert surface("tasty", "ne") == "oishi sou da ne"
    assert surface("banana", "ka", "kana") == "バナナですか"
    assert surface("apple", "yo", "english") == "This is an apple"
    assert surface("apple", "ka", "english") == "Is this an apple?"
    assert surface("tasty", "ne", "english") == "It looks tasty, isn't it"


def test_surface_variant_wraps() -> None:
    n = len(surfaces("apple", "yo"))
    assert surface("apple", "yo", variant=n) == surface("apple", "yo", variant=0)


def test_surface_unknown_names() -> None:
    with pytest.raises(WorldError, match="unknown content word 'pear'"):
        surface("pear", "yo")
    with pytest.raises(WorldError, match="unknown particle 'wa'"):
        surface("apple", "wa")


# --------------------------------------------------------------------------- files


def _write(tmp_path: Path, data: object, name: str = "lex.json") -> Path:
    p = tmp_path / name
    p.write_text(json.dumps(data, ensure_ascii=False), encoding="utf-8")
    return p


def test_load_default_and_roundtrip(tmp_path: Path) -> None:
    assert load_lexicon() is default_lexicon()
    p = tmp_path / "lex.json"
    p.write_bytes(msgspec.json.encode(LEX))
    assert load_lexicon(p) == LEX


@pytest.mark.parametrize(("mutate", "message"), [
    (lambda d: d["words"].pop("tasty"), "field 'words' lacks tasty"),
    (lambda d: d["particles"].pop("ne"), "field 'particles' lacks ne"),
    (lambda d: d["words"].__setitem__("pear", d["words"]["apple"] | {
        "romaji": ["nashi"], "kana": ["なし"], "english": ["pear"]}), "names pear, unknown"),
    (lambda d: d["words"]["banana"]["romaji"].append("ringo"), "form 'ringo' belongs to both"),
    (lambda d: d["words"]["apple"].__setitem__("romaji", 3), "not a valid lexicon file"),
    (lambda d: d.__setitem__("colour", "red"), "not a valid lexicon file"),
    (lambda d: d["english_templates"]["noun"].__setitem__("yo", ["this is"]), "lacks {w}"),
    (lambda d: d["particles"]["ka"].__setitem__("copulas", ["dayo"]), "unknown copula"),
    (lambda d: d["english_templates"]["noun"].__setitem__("yo", ["{w}"]), "does not parse back"),
    (lambda d: d["words"]["banana"]["romaji"].append("ringoda"), "'ringo da yo' for (apple, yo) "
     "does not parse back: ambiguous"),
])
def test_bad_lexicon_file(tmp_path: Path, mutate: object, message: str) -> None:
    data = json.loads(msgspec.json.encode(LEX))
    mutate(data)  # type: ignore[operator]
    p = _write(tmp_path, data)
    with pytest.raises(WorldError) as info:
        load_lexicon(p)
    text = str(info.value)
    assert str(p) in text and message in text and "\n" not in text


def test_unreadable_lexicon_file(tmp_path: Path) -> None:
    with pytest.raises(WorldError, match="cannot read lexicon file"):
        load_lexicon(tmp_path / "missing.json")
    p = tmp_path / "broken.json"
    p.write_text("{not json")
    with pytest.raises(WorldError, match=r"broken\.json: not a valid lexicon file"):
        load_lexicon(p)


def test_surfaces_are_every_form_spaced_and_compact() -> None:
    """Every sentence the robot's partner may type, in order: romaji spaced and compact,
    with and without the copula (ka takes none too); kana never spaced; English from the
    templates. A stray space from an empty copula or a kana form with spaces would not
    parse as the person typed it."""
    assert surfaces("apple", "ka", "romaji") == ("ringo desu ka", "ringodesuka", "ringo ka",
                                                 "ringoka")
    assert surfaces("apple", "ka", "kana") == ("りんごですか", "りんごか", "リンゴですか",
                                               "リンゴか", "林檎ですか", "林檎か")
    assert surfaces("apple", "ka", "english") == ("Is this an apple?", "Is it an apple?")


def test_unknown_names_list_what_is_known() -> None:
    for call, message in [
        (lambda: surface("pear", "yo"),
         "unknown content word 'pear' (known: apple, banana, tasty)"),
        (lambda: surface("apple", "wa"), "unknown particle 'wa' (known: yo, ne, ka)"),
        (lambda: surface("apple", "yo", "hiragana"),  # type: ignore[arg-type]
         "unknown surface style 'hiragana' (known: romaji, kana, english)"),
    ]:
        with pytest.raises(WorldError) as info:
            call()
        assert str(info.value) == message


def test_a_multi_word_romaji_form_is_compacted_whole() -> None:
    """'oishi sou' written compact is 'oishisoudayo' (no space left inside the form)."""
    romaji = surfaces("tasty", "yo", "romaji")
    assert romaji[:2] == ("oishi sou da yo", "oishisoudayo")
    assert [f for f in romaji if " " in f and not f.endswith((" da yo", " desu yo"))] == []


def test_surface_writes_with_the_lexicon_it_is_given() -> None:
    lex = default_lexicon()
    words = dict(lex.words)
    words["apple"] = msgspec.structs.replace(words["apple"], romaji=("pomme",))
    lab = msgspec.structs.replace(lex, words=words)
    assert surface("apple", "yo", lexicon=lab) == "pomme da yo"
    assert surface("apple", "yo") == "ringo da yo"


def test_a_question_mark_asks_only_when_a_particle_is_the_question() -> None:
    """Without an ``english_question`` particle, '?' reads as no particle at all."""
    lex = default_lexicon()
    particles = dict(lex.particles)
    particles["ka"] = msgspec.structs.replace(particles["ka"], english_question=False)
    lab = msgspec.structs.replace(lex, particles=particles)
    assert try_parse("an apple?") == Parse(word="apple", particle="ka")
    assert try_parse("an apple?", lab) == ParseFailure(
        reason="no sentence-final particle in 'an apple?'")


def test_a_lexicon_hashes_by_its_content() -> None:
    """The compiled lexicon is cached by the lexicon: equal content, one entry; a changed
    lexicon, another."""
    lex = default_lexicon()
    again = msgspec.json.decode(msgspec.json.encode(lex), type=type(lex))
    assert again is not lex and hash(again) == hash(lex)
    renamed = msgspec.structs.replace(lex, name="lab")
    assert hash(renamed) != hash(lex)
