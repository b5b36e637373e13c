"""The pure session core (``dalog.record.core``): what it records of what it is given.

Protects what mutation testing found unprotected: a custom lexicon parses the utterances
(not the built-in one); an undo keeps its reason; a decision after a correction counts its
attempt; :func:`make_session_start` records the world, metadata, lexicon name, operator
and experiment it was given; each refusal tells the operator the turn it is about; a
perception keeps its confidence; an utterance and a correction carry the label of the
(corrected) object, their text and their reason; word and particle replace the parse only
together; an input outside its schema is refused before the learner steps.
"""

from __future__ import annotations

from collections.abc import Callable

import msgspec
import pytest

from dalog import events as ev
from dalog.errors import ParseError, ProtocolError
from dalog.record.core import SessionCore, make_session_start
from dalog.world import default_world
from dalog.world.lexicon import default_lexicon

from scripted import message_of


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
    core.reward(-1)
    (undo,) = [e for e in core.undo() if isinstance(e, ev.Undo)]
    assert undo.reason == ""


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


# -- what the operator is told, exactly ---------------------------------------------------

def _refusal(call: Callable[[], object]) -> str:
    return message_of(call, ProtocolError)


def test_a_refusal_names_the_turn_it_is_about() -> None:
    core = _core()
    assert _refusal(lambda: core.reward(1)) == "a reward needs a decision to judge"
    assert _refusal(lambda: core.hear("ringo da yo")) == (
        "an utterance needs a perception first (turn 1 has none)")
    core.perceive("apple", "operator")
    core.hear("ringo da yo")
    assert _refusal(lambda: core.perceive("banana", "operator")) == (
        "turn 1 awaits its reward (+ or -) before a new perception")
    core.reward(1)
    assert _refusal(lambda: core.reward(1)) == (
        "a reward needs a decision to judge (turn 1 is already judged)")
    assert _refusal(lambda: core.hear("ringo da yo")) == (
        "an utterance needs a perception first (turn 2 has none)")
    assert _refusal(lambda: core.reward(0)) == (
        "a reward needs a decision to judge (turn 1 is already judged)")


def test_a_reward_other_than_plus_or_minus_one_is_refused_with_its_value() -> None:
    core = _core()
    core.perceive("apple", "operator")
    core.hear("ringo da yo")
    assert _refusal(lambda: core.reward(2)) == "a reward is +1 or -1, not 2"
    assert core.awaiting_reward


def test_a_closed_session_refuses_every_input_and_undo() -> None:
    core = _core()
    core.perceive("apple", "operator")
    core.hear("ringo da yo")
    core.reward(1)
    core.end("completed")
    assert _refusal(lambda: core.undo()) == "the session is closed"
    assert _refusal(lambda: core.perceive("apple", "operator")) == "the session is closed"


def test_a_correction_of_both_or_neither_is_refused() -> None:
    core = _core()
    core.perceive("apple", "operator")
    core.hear("ringo da yo")
    message = "a correction replaces either the object or the utterance"
    assert _refusal(lambda: core.correct()) == message
    assert _refusal(lambda: core.correct(obj="banana", text="banana da yo")) == message


def test_an_input_outside_its_schema_is_refused_naming_its_kind() -> None:
    core = _core()
    message = _refusal(lambda: core.perceive("apple", "operator", confidence=1.5))
    assert message.startswith("the perception does not fit its schema: ")
    assert core.turn == 0  # nothing was stepped
    with pytest.raises(ProtocolError, match=r"^the session_start does not fit its schema: "):
        make_session_start(learner="stepwise", participant="p" * 201, seed=1)


# -- what is recorded ---------------------------------------------------------------------

def test_a_perception_keeps_its_confidence_and_clears_the_last_decision() -> None:
    core = _core()
    assert core.last_decision is None
    (p,) = [e for e in core.perceive("apple", "camera", confidence=0.75)
            if isinstance(e, ev.Perception)]
    assert (p.object, p.source, p.confidence) == ("apple", "camera", 0.75)
    assert core.last_decision is None
    (d,) = [e for e in core.hear("ringo da yo") if isinstance(e, ev.Decision)]
    assert core.last_decision == d
    core.reward(1)
    core.perceive("banana", "operator")
    assert core.last_decision is None


def test_an_utterance_is_labelled_by_the_object_it_is_about() -> None:
    core = _core()
    core.perceive("banana", "operator")
    (u,) = [e for e in core.hear("ringo da yo") if isinstance(e, ev.Utterance)]
    assert (u.word, u.label) == ("apple", "no")
    core.reward(-1)
    core.perceive("banana", "operator")
    (u,) = [e for e in core.hear("banana da yo") if isinstance(e, ev.Utterance)]
    assert (u.word, u.label) == ("banana", "yes")


def test_word_and_particle_given_together_replace_the_parse() -> None:
    core = _core()
    core.perceive("banana", "operator")
    (u,) = [e for e in core.hear("ringo da yo", word="banana", particle="ka")
            if isinstance(e, ev.Utterance)]
    assert (u.text, u.word, u.particle, u.label) == ("ringo da yo", "banana", "ka", "yes")


@pytest.mark.parametrize("given", [{"word": "banana"}, {"particle": "ka"}])
def test_a_word_or_a_particle_alone_does_not_replace_the_parse(given: dict[str, str]) -> None:
    core = _core()
    core.perceive("apple", "operator")
    (u,) = [e for e in core.hear("ringo da yo", **given) if isinstance(e, ev.Utterance)]
    assert (u.word, u.particle, u.label) == ("apple", "yo", "yes")
    core.correct(text="ringo da ne", **given)  # the same rule for a corrected utterance
    (c,) = [e for e in core.correct(text="ringo desu ka", **given)
            if isinstance(e, ev.Correction)]
    assert (c.word, c.particle) == ("apple", "ka")


@pytest.mark.parametrize(("obj", "text", "after"), [
    ("banana", "ringo da yo", "no"), ("apple", "ringo da yo", "yes"),
    ("apple", "banana da yo", "no"), ("banana", "banana da yo", "yes")])
def test_a_corrected_object_relabels_the_utterance(obj: str, text: str, after: str) -> None:
    core = _core()
    first = "apple" if obj == "banana" else "banana"
    core.perceive(first, "operator")
    core.hear(text)
    (c,) = [e for e in core.correct(obj=obj, reason="wrong fruit")
            if isinstance(e, ev.Correction)]
    assert (c.target, c.object, c.label, c.reason) == ("perception", obj, after, "wrong fruit")


def test_an_object_corrected_before_the_utterance_has_no_label() -> None:
    core = _core()
    core.perceive("apple", "operator")
    (c,) = [e for e in core.correct(obj="banana") if isinstance(e, ev.Correction)]
    assert (c.object, c.label, c.reason) == ("banana", None, "")


def test_a_corrected_utterance_keeps_its_text_label_and_reason() -> None:
    core = _core()
    core.perceive("apple", "operator")
    core.hear("banana da yo")
    (c,) = [e for e in core.correct(text="ringo da ka", reason="misheard")
            if isinstance(e, ev.Correction)]
    assert (c.target, c.text, c.word, c.particle) == ("utterance", "ringo da ka", "apple", "ka")
    assert (c.label, c.reason) == ("yes", "misheard")
    (c,) = [e for e in core.correct(text="banana da ne") if isinstance(e, ev.Correction)]
    assert (c.label, c.reason) == ("no", "")


def test_a_session_start_defaults_to_empty_names_and_a_fresh_seed() -> None:
    start = make_session_start(learner="stepwise", participant="P")
    assert (start.experiment, start.operator, start.lexicon) == ("", "", "")
    assert isinstance(start.seed, int) and start.seed >= 0
