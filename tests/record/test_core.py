"""The pure session core (``dalog.record.core``): what it records of what it is given.

Protects what mutation testing found unprotected: a custom lexicon parses the utterances
(not the built-in one); an undo keeps its reason; a decision after a correction counts its
attempt; :func:`make_session_start` records the world, metadata, lexicon name, operator
and experiment it was given.
"""

from __future__ import annotations

import msgspec
import pytest

from dalog import events as ev
from dalog.errors import ParseError
from dalog.record.core import SessionCore, make_session_start
from dalog.world import default_world
from dalog.world.lexicon import default_lexicon


def _core(lexicon: object = None, **kw: object) -> SessionCore:
    start = make_session_start(learner="stepwise", participant="P", seed=1, **kw)  # type: ignore[arg-type]
    return SessionCore(start, lexicon=lexicon)  # type: ignore[arg-type]


def _lexicon_with_apple_as(form: str) -> object:
    lex = default_lexicon()
    words = dict(lex.words)
    words["apple"] = msgspec.structs.replace(words["apple"], romaji=(form,))
    return msgspec.structs.replace(lex, words=words)


def test_a_custom_lexicon_parses_the_utterances() -> None:
    core = _core(_lexicon_with_apple_as("pomme"))
    core.perceive("apple", "operator")
    out = core.hear("pomme da yo")
    (utterance,) = [e for e in out if isinstance(e, ev.Utterance)]
    assert (utterance.word, utterance.particle) == ("apple", "yo")
    # and the built-in form it replaced is no longer known to it
    fresh = _core(_lexicon_with_apple_as("pomme"))
    fresh.perceive("apple", "operator")
    with pytest.raises(ParseError):
        fresh.hear("ringo da yo")


def test_an_undo_records_its_reason() -> None:
    core = _core()
    core.perceive("apple", "operator")
    core.hear("ringo da yo")
    core.reward(1)
    (undo,) = [e for e in core.undo(reason="mis-keyed") if isinstance(e, ev.Undo)]
    assert undo.reason == "mis-keyed" and undo.target == "reward"


def test_a_decision_after_a_correction_counts_its_attempt() -> None:
    core = _core()
    core.perceive("apple", "operator")
    (first,) = [e for e in core.hear("ringo da yo") if isinstance(e, ev.Decision)]
    (second,) = [e for e in core.correct(text="banana da ka") if isinstance(e, ev.Decision)]
    (third,) = [e for e in core.correct(obj="banana") if isinstance(e, ev.Decision)]
    assert (first.attempt, second.attempt, third.attempt) == (0, 1, 2)
    assert (second.word, second.particle, third.object) == ("banana", "ka", "banana")


def test_the_session_start_keeps_what_it_was_given() -> None:
    world = default_world()
    start = make_session_start(
        learner="switching", participant="P7", seed=9, experiment="exp1", operator="op",
        metadata={"room": "lab 2", "n": 3}, world=world, lexicon="fruits-ja",
        params={"alpha": 0.2})
    assert (start.learner, start.participant, start.seed) == ("switching", "P7", 9)
    assert (start.experiment, start.operator, start.lexicon) == ("exp1", "op", "fruits-ja")
    assert start.metadata == {"room": "lab 2", "n": 3}
    assert start.world == world
    assert start.params["alpha"] == 0.2


def test_the_session_start_keeps_another_world() -> None:
    world = msgspec.structs.replace(default_world(), name="fruits-test")
    start = make_session_start(learner="stepwise", participant="P", seed=1, world=world)
    assert start.world.name == "fruits-test"
