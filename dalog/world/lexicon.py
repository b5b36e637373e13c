"""Surface forms of the world's words and particles, the utterance parser and its inverse.

The lexicon (``dalog/data/lexicon.json`` by default) lists, for each content word and
each sentence-final particle of the world, how people write it: romaji, kana/kanji and an
English gloss. Two grammars read an utterance:

Japanese (any script, spacing free)
    ``<word form> [<copula form>] <particle form>`` after removing every space, e.g.
    ``ringo da yo``, ``ringodayo``, ``りんごだよ``, ``バナナですか``, ``oishi sou da ne``.
English gloss
    ``[<opener>] [<article>] <word form> [, <tag>] [?]``, e.g. ``this is an apple`` (yo),
    ``is this a banana?`` (ka), ``it looks tasty, isn't it`` (ne). The particle is the
    tag's (``isn't it``, ``right`` -> ne) if there is a tag, else the question particle
    (ka) if the text ends with ``?``, else the opener's (``this is`` -> yo, ``is this`` -> ka).

Both grammars ignore case, full-width/half-width differences (NFKC), apostrophes and
leading/trailing punctuation (``. ! ? 。 ！ ？ ～ ー``); only the English grammar reads a
trailing ``?``. A text parses when exactly one (word, particle) reading exists; otherwise
:func:`parse` raises :class:`~dalog.errors.ParseError` with a one-line reason.

:func:`surface` goes the other way: it writes a (word, particle) combination as romaji,
kana or English, in one of several variants (used by the simulated teachers).
"""

from __future__ import annotations

import unicodedata
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Final, Literal

import msgspec

from dalog.errors import ParseError, WorldError
from dalog.events import Name, World
from dalog.run.inputs import read_input
from dalog.world import default_world

DEFAULT_LEXICON_FILE: Final = "lexicon.json"

Style = Literal["romaji", "kana", "english"]
STYLES: Final[tuple[Style, ...]] = ("romaji", "kana", "english")
EnglishKind = Literal["noun", "predicate"]

_TRAILING: Final = " \t\r\n.!?。！？～~〜ー…,、"
_APOSTROPHES: Final = "'’‘`´"
_SEPARATORS: Final = ",、;:"
_SHOWN_MAX: Final = 60


# --------------------------------------------------------------------------- the file


class WordForms(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """How one content word is written.

    ``romaji``, ``kana`` (kana and kanji) and ``english`` are all accepted by the Japanese
    grammar; ``english`` also by the English one. ``english_phrase`` (e.g. ``an apple``)
    and ``english_kind`` choose the English sentences :func:`surface` writes.
    """

    romaji: tuple[str, ...]
    kana: tuple[str, ...]
    english: tuple[str, ...]
    english_phrase: str
    english_kind: EnglishKind


class CopulaForms(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """How one copula (``da``, ``desu``) is written; copulas are optional when parsing."""

    romaji: tuple[str, ...]
    kana: tuple[str, ...]


class ParticleForms(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """How one sentence-final particle is written, and its English cues.

    ``copulas`` names the copulas :func:`surface` puts before this particle (``""`` for
    none: ``ringo ka``); parsing accepts any copula or none. ``english_question`` marks
    the one particle that a trailing ``?`` signals in English.
    """

    romaji: tuple[str, ...]
    kana: tuple[str, ...]
    copulas: tuple[str, ...]
    english_openers: tuple[str, ...] = ()
    english_tags: tuple[str, ...] = ()
    english_question: bool = False


class Lexicon(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Surface forms of every content word, copula and particle of a world."""

    name: str
    words: dict[Name, WordForms]
    copulas: dict[Name, CopulaForms]
    particles: dict[Name, ParticleForms]
    english_articles: tuple[str, ...]
    #: ``english_templates[kind][particle]``: sentences with ``{w}`` for the phrase.
    english_templates: dict[EnglishKind, dict[Name, tuple[str, ...]]]

    def __hash__(self) -> int:  # dict fields make the generated hash fail
        return hash(msgspec.json.encode(self))


class Parse(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """What an utterance says: its content word and its sentence-final particle."""

    word: Name
    particle: Name


class ParseFailure(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Why an utterance did not parse (one line), as returned by :func:`try_parse`."""

    reason: str


# --------------------------------------------------------------------------- normalizing


def _fold(text: str) -> str:
    """NFKC, lower case, apostrophes removed."""
    folded = unicodedata.normalize("NFKC", text).lower()
    return "".join(ch for ch in folded if ch not in _APOSTROPHES)


def _compact(form: str) -> str:
    """A form as the Japanese grammar compares it: folded, without spaces or commas."""
    folded = _fold(form).strip(_TRAILING)
    return "".join(ch for ch in folded if not ch.isspace() and ch not in _SEPARATORS)


def _tokens(form: str) -> tuple[str, ...]:
    """A form as the English grammar compares it: folded words."""
    folded = _fold(form).strip(_TRAILING)
    for sep in _SEPARATORS:
        folded = folded.replace(sep, " ")
    return tuple(folded.split())


def _shown(text: str) -> str:
    one_line = " ".join(text.split())
    if len(one_line) > _SHOWN_MAX:
        one_line = one_line[: _SHOWN_MAX - 3] + "..."
    return f"'{one_line}'"


# --------------------------------------------------------------------------- compiled


@dataclass(frozen=True)
class _Compiled:
    """The lexicon as lookup tables (built once per lexicon)."""

    ja_words: tuple[tuple[str, str], ...]  # (compact form, word), in lexicon order
    ja_copulas: tuple[str, ...]  # compact copula forms, "" first
    ja_particles: dict[str, str]  # compact particle form -> particle
    en_words: tuple[tuple[tuple[str, ...], str], ...]  # (tokens, word)
    en_articles: frozenset[str]
    en_openers: dict[tuple[str, ...], str]  # tokens -> particle
    en_tags: dict[tuple[str, ...], str]
    en_question: str | None


def _compile(lex: Lexicon) -> _Compiled:
    ja_words: dict[str, str] = {}
    en_words: dict[tuple[str, ...], str] = {}
    for word, forms in lex.words.items():
        for form in (*forms.romaji, *forms.kana, *forms.english):
            ja_words[_compact(form)] = word
        for form in forms.english:
            en_words[_tokens(form)] = word
    copulas = {_compact(f) for c in lex.copulas.values() for f in (*c.romaji, *c.kana)}
    ja_particles: dict[str, str] = {}
    openers: dict[tuple[str, ...], str] = {}
    tags: dict[tuple[str, ...], str] = {}
    question: str | None = None
    for particle, pf in lex.particles.items():
        for form in (*pf.romaji, *pf.kana):
            ja_particles[_compact(form)] = particle
        for form in pf.english_openers:
            openers[_tokens(form)] = particle
        for form in pf.english_tags:
            tags[_tokens(form)] = particle
        if pf.english_question:
            question = particle
    return _Compiled(
        ja_words=tuple(ja_words.items()),
        ja_copulas=tuple(sorted(copulas | {""})),
        ja_particles=ja_particles,
        en_words=tuple(en_words.items()),
        en_articles=frozenset(t for a in lex.english_articles for t in _tokens(a)),
        en_openers=openers,
        en_tags=tags,
        en_question=question,
    )


@cache
def _compiled(lex: Lexicon) -> _Compiled:
    return _compile(lex)


# --------------------------------------------------------------------------- validation


def _fail(where: str, message: str) -> WorldError:
    return WorldError(f"{where}: {message}")


def validate_lexicon(lex: Lexicon, world: World | None = None, where: str = "<lexicon>") -> Lexicon:
    """Check a lexicon on its own and against ``world`` (default: the default world).

    Every world word and particle must have surface forms and the lexicon must name no
    others; no form may be empty (English openers and tags included) and no surface form
    may belong to two words (or two particles); the English templates must cover every
    kind and particle; and every sentence :func:`surface` can write must parse back to its
    own (word, particle). Raises WorldError naming ``where`` and the field.
    """
    world = default_world() if world is None else world
    for field, have, want in (("words", lex.words, world.words),
                              ("particles", lex.particles, world.particles)):
        missing = [n for n in want if n not in have]
        if missing:
            raise _fail(where, f"field '{field}' lacks {', '.join(missing)} of world "
                               f"'{world.name}'")
        extra = [n for n in have if n not in want]
        if extra:
            raise _fail(where, f"field '{field}' names {', '.join(extra)}, unknown to world "
                               f"'{world.name}'")
    seen: dict[str, str] = {}
    for word, wf in lex.words.items():
        if not (wf.romaji or wf.kana or wf.english):
            raise _fail(where, f"field 'words.{word}' has no surface forms")
        if not wf.english or not wf.romaji or not wf.kana:
            raise _fail(where, f"field 'words.{word}' needs romaji, kana and english forms")
        for form in (*wf.romaji, *wf.kana, *wf.english):
            key = _compact(form)
            if not key:
                raise _fail(where, f"field 'words.{word}' has an empty form '{form}'")
            if seen.setdefault(key, word) != word:
                raise _fail(where, f"form '{form}' belongs to both '{seen[key]}' and '{word}'")
        if not _tokens(wf.english_phrase):
            raise _fail(where, f"field 'words.{word}.english_phrase' is empty")
    for cop, cf in lex.copulas.items():
        for form in (*cf.romaji, *cf.kana):
            if not _compact(form):
                raise _fail(where, f"field 'copulas.{cop}' has an empty form")
        if not cf.romaji or not cf.kana:
            raise _fail(where, f"field 'copulas.{cop}' needs romaji and kana forms")
    pseen: dict[str, str] = {}
    questions = [p for p, pf in lex.particles.items() if pf.english_question]
    if len(questions) > 1:
        raise _fail(where, f"more than one particle has english_question: {', '.join(questions)}")
    for particle, pf in lex.particles.items():
        if not pf.romaji or not pf.kana:
            raise _fail(where, f"field 'particles.{particle}' needs romaji and kana forms")
        for form in (*pf.romaji, *pf.kana):
            key = _compact(form)
            if not key:
                raise _fail(where, f"field 'particles.{particle}' has an empty form")
            if pseen.setdefault(key, particle) != particle:
                raise _fail(where, f"form '{form}' belongs to both particles '{pseen[key]}' "
                                   f"and '{particle}'")
        for field, forms in (("english_openers", pf.english_openers),
                             ("english_tags", pf.english_tags)):
            if any(not _tokens(form) for form in forms):
                raise _fail(where, f"field 'particles.{particle}.{field}' has an empty form")
        if not pf.copulas:
            raise _fail(where, f"field 'particles.{particle}.copulas' is empty (use \"\" for "
                               "none)")
        for cop in pf.copulas:
            if cop and cop not in lex.copulas:
                raise _fail(where, f"field 'particles.{particle}.copulas' names unknown copula "
                                   f"'{cop}'")
    kinds = {wf.english_kind for wf in lex.words.values()}
    for kind in sorted(kinds):
        table = lex.english_templates.get(kind)
        if table is None:
            raise _fail(where, f"field 'english_templates' lacks kind '{kind}'")
        for particle in world.particles:
            templates = table.get(particle)
            if not templates:
                raise _fail(where, f"field 'english_templates.{kind}.{particle}' is empty")
            for t in templates:
                if "{w}" not in t:
                    raise _fail(where, f"template '{t}' in 'english_templates.{kind}."
                                       f"{particle}' lacks {{w}}")
    for word in world.words:
        for particle in world.particles:
            for style in STYLES:
                for text in surfaces(word, particle, style, lex):
                    got = try_parse(text, lex)
                    if got != Parse(word=word, particle=particle):
                        why = got.reason if isinstance(got, ParseFailure) else (
                            f"reads as ({got.word}, {got.particle})")
                        raise _fail(where, f"generated sentence '{text}' for ({word}, "
                                           f"{particle}) does not parse back: {why}")
    return lex


def parse_lexicon(data: bytes, where: str = "<lexicon>", world: World | None = None) -> Lexicon:
    """Decode and validate a lexicon from JSON bytes."""
    try:
        lex = msgspec.json.decode(data, type=Lexicon)
    except (msgspec.ValidationError, msgspec.DecodeError) as exc:
        raise WorldError(f"{where}: not a valid lexicon file: {exc}") from None
    return validate_lexicon(lex, world, where)


@cache
def default_lexicon() -> Lexicon:
    """The lexicon shipped with dalog (for the default world)."""
    data = resources.files("dalog").joinpath("data", DEFAULT_LEXICON_FILE).read_bytes()
    return parse_lexicon(data, f"dalog/data/{DEFAULT_LEXICON_FILE}")


def load_lexicon(path: str | Path | None = None, world: World | None = None) -> Lexicon:
    """The lexicon in ``path`` (validated against ``world``), or the default lexicon."""
    if path is None:
        return default_lexicon() if world is None else validate_lexicon(
            default_lexicon(), world, f"dalog/data/{DEFAULT_LEXICON_FILE}")
    p = Path(path)
    return parse_lexicon(read_input(p, "lexicon", WorldError), str(p), world)


# --------------------------------------------------------------------------- parsing


@dataclass(frozen=True)
class _Attempt:
    """One grammar's outcome: readings found, or how far it got and why it failed."""

    readings: frozenset[tuple[str, str]]
    progress: int  # 0: no content word, 1: a content word, 2: parsed
    reason: str


def _words_in_compact(c: _Compiled, compact: str) -> set[str]:
    return {word for form, word in c.ja_words if form in compact}


def _japanese(c: _Compiled, text: str, compact: str) -> _Attempt:
    readings: set[tuple[str, str]] = set()
    found_word = False
    rests: list[tuple[str, str]] = []  # (word, what followed it) for the reason
    for form, word in c.ja_words:
        if not compact.startswith(form):
            continue
        found_word = True
        rest = compact[len(form):]
        for cop in c.ja_copulas:
            if rest.startswith(cop):
                tail = rest[len(cop):]
                particle = c.ja_particles.get(tail)
                if particle is not None:
                    readings.add((word, particle))
                else:
                    rests.append((word, tail))
    if readings:
        return _Attempt(frozenset(readings), 2, "")
    several = _words_in_compact(c, compact)
    if len(several) > 1:
        return _Attempt(frozenset(), 1, f"several content words ({', '.join(sorted(several))}) "
                                        f"in {_shown(text)}")
    if not found_word:
        return _Attempt(frozenset(), 0, f"unknown content word in {_shown(text)}")
    if any(tail == "" for _, tail in rests):
        return _Attempt(frozenset(), 1, f"no sentence-final particle in {_shown(text)}")
    tail = min((t for _, t in rests), key=len)
    return _Attempt(frozenset(), 1, f"unknown sentence-final particle '{tail}' in "
                                    f"{_shown(text)}")


def _english(c: _Compiled, text: str, tokens: tuple[str, ...], question: bool) -> _Attempt:
    readings: set[tuple[str, str]] = set()
    found: set[str] = set()
    leftovers: list[str] = []
    no_cue = False
    n = len(tokens)
    for form, word in c.en_words:
        k = len(form)
        for i in range(n - k + 1):
            if tokens[i:i + k] != form:
                continue
            found.add(word)
            prefix, suffix = tokens[:i], tokens[i + k:]
            if prefix and prefix[-1] in c.en_articles:
                prefix = prefix[:-1]
            opener = c.en_openers.get(prefix) if prefix else None
            tag = c.en_tags.get(suffix) if suffix else None
            if (prefix and opener is None) or (suffix and tag is None):
                extra = [*(prefix if opener is None else ()), *(suffix if tag is None else ())]
                leftovers.append(" ".join(extra))
                continue
            if tag is not None:
                particle: str | None = tag
            elif question and c.en_question is not None:
                particle = c.en_question
            else:
                particle = opener
            if particle is None:
                no_cue = True
            else:
                readings.add((word, particle))
    if readings:
        return _Attempt(frozenset(readings), 2, "")
    if len(found) != 1:
        # no content word, or several: the Japanese grammar, which looks for the English
        # forms too, says so, and its reason wins the tie
        return _Attempt(frozenset(), 0, "")
    if no_cue:
        return _Attempt(frozenset(), 1, f"no sentence-final particle in {_shown(text)}")
    return _Attempt(frozenset(), 1, f"unexpected words '{min(leftovers, key=len)}' in "
                                    f"{_shown(text)}")


def try_parse(text: str, lexicon: Lexicon | None = None) -> Parse | ParseFailure:
    """Like :func:`parse` but returns a :class:`ParseFailure` instead of raising."""
    lex = default_lexicon() if lexicon is None else lexicon
    c = _compiled(lex)
    folded = _fold(text)
    stripped = folded.strip(_TRAILING)
    if not stripped:
        return ParseFailure(reason="empty utterance")
    question = "?" in folded[len(folded.rstrip(_TRAILING)):]
    compact = _compact(text)
    attempts = (_japanese(c, text, compact), _english(c, text, _tokens(text), question))
    readings = attempts[0].readings | attempts[1].readings
    if len(readings) == 1:
        word, particle = next(iter(readings))
        return Parse(word=word, particle=particle)
    if readings:
        options = ", ".join(f"({w}, {p})" for w, p in sorted(readings))
        return ParseFailure(reason=f"ambiguous utterance {_shown(text)}: reads as {options}")
    best = max(attempts, key=lambda a: a.progress)  # the first (Japanese) on a tie
    return ParseFailure(reason=best.reason)


def parse(text: str, lexicon: Lexicon | None = None) -> Parse:
    """The (word, particle) of an utterance; ParseError with a one-line reason if none.

    Reasons: ``empty utterance``, ``unknown content word in '...'``, ``no sentence-final
    particle in '...'``, ``unknown sentence-final particle '...' in '...'``, ``several
    content words (...) in '...'``, ``unexpected words '...' in '...'``, ``ambiguous
    utterance '...': reads as (...), (...)``.
    """
    result = try_parse(text, lexicon)
    if isinstance(result, ParseFailure):
        raise ParseError(result.reason)
    return result


# --------------------------------------------------------------------------- generating


def surfaces(word: str, particle: str, style: Style = "romaji",
             lexicon: Lexicon | None = None) -> tuple[str, ...]:
    """Every sentence :func:`surface` can write for (word, particle) in ``style``.

    romaji: each romaji word form x each copula natural before the particle x spaced
    (``ringo da yo``) or compact (``ringodayo``); kana: each kana word form x copula kana
    x particle kana (``りんごだよ``, ``リンゴですか``); english: the templates of
    the word's kind with its phrase, first letter capitalised (``Is this an apple?``).
    """
    lex = default_lexicon() if lexicon is None else lexicon
    wf = lex.words.get(word)
    pf = lex.particles.get(particle)
    if wf is None:
        raise WorldError(f"unknown content word '{word}' (known: {', '.join(lex.words)})")
    if pf is None:
        raise WorldError(f"unknown particle '{particle}' (known: {', '.join(lex.particles)})")
    out: list[str] = []
    if style == "romaji":
        for w in wf.romaji:
            for cop in pf.copulas:
                cform = lex.copulas[cop].romaji[0] if cop else ""
                parts = [w, cform, pf.romaji[0]] if cform else [w, pf.romaji[0]]
                out.append(" ".join(parts))
                out.append("".join(parts).replace(" ", ""))
    elif style == "kana":
        for w in wf.kana:
            for cop in pf.copulas:
                cform = lex.copulas[cop].kana[0] if cop else ""
                out.append(f"{w}{cform}{pf.kana[0]}")
    elif style == "english":
        for template in lex.english_templates[wf.english_kind][particle]:
            sentence = template.replace("{w}", wf.english_phrase)
            out.append(sentence[:1].upper() + sentence[1:])
    else:
        raise WorldError(f"unknown surface style '{style}' (known: {', '.join(STYLES)})")
    return tuple(dict.fromkeys(out))


def surface(word: str, particle: str, style: Style = "romaji", variant: int = 0,
            lexicon: Lexicon | None = None) -> str:
    """An utterance text for (word, particle): ``surfaces(...)[variant % len(...)]``.

    ``surface("apple", "yo")`` is ``ringo da yo``; ``surface("banana", "ka", "kana")``
    ``バナナですか``; ``surface("tasty", "ne", "english")`` ``It looks tasty, isn't it``.
    """
    options = surfaces(word, particle, style, lexicon)
    return options[variant % len(options)]
