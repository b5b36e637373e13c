"""The turn protocol (``dalog.world.protocol``) as a recording's reader meets it: what each
refusal says, which correction is complete, and which events ``without_undone`` keeps.

Protects: a refused input's message names its kind, turn, seq and the open turn; a
correction that lacks its fields is refused (an utterance correction needs word *and*
particle); a correction naming an unknown object, word or particle gets the WorldError
that lists the known names (unless no turn is open, which is said first); a second
session start and a derived event are refused as inputs; a derived event before any
input is kept by ``without_undone``, not dropped.
"""

from __future__ import annotations

import msgspec
import pytest

from dalog.errors import ProtocolError, WorldError
from dalog.events import Correction, Decision, Event, Perception, SessionEnd, Undo, Utterance
from dalog.world import default_world
from dalog.world.protocol import START, TurnCursor, advance, require_start, without_undone

from scripted import message_of, perception, reward, start, utterance

WORLD = default_world()


def _cursor(*events: Event) -> TurnCursor:
    cursor = START
    for e in events:
        cursor, _ = advance(cursor, e, WORLD)
    return cursor


def _error(cursor: TurnCursor, event: Event) -> str:
    return message_of(lambda: advance(cursor, event, WORLD), ProtocolError)


def test_a_second_perception_is_refused_naming_the_open_turn() -> None:
    open_turn = _cursor(perception(1, "apple", 1))
    assert _error(open_turn, perception(2, "banana", 2)) == (
        "perception at turn 2 (seq 2): turn 1 is still open (no reward yet); correct the "
        "perception with a Correction instead")


def test_a_perception_correction_without_an_object_is_refused() -> None:
    c = Correction(seq=2, turn=1, target="perception")
    assert _error(_cursor(perception(1, "apple", 1)), c) == (
        "correction at turn 1 (seq 2): a perception correction must set 'object'")


@pytest.mark.parametrize("fields", [{"word": "apple"}, {"particle": "yo"}, {}])
def test_an_utterance_correction_needs_word_and_particle(fields: dict[str, str]) -> None:
    cursor = _cursor(perception(1, "apple", 1), utterance(1, "apple", "apple", "yo", 2))
    c = Correction(seq=5, turn=1, target="utterance", text="ringo", **fields)  # type: ignore[arg-type]
    assert _error(cursor, c) == (
        "correction at turn 1 (seq 5): an utterance correction must set 'word' and 'particle'")


@pytest.mark.parametrize(("fields", "message"), [
    ({"target": "perception", "object": "pear"}, "unknown object 'pear' (known: apple, banana)"),
    ({"target": "utterance", "text": "x", "word": "pear", "particle": "yo"},
     "unknown content word 'pear' (known: apple, banana, tasty)"),
    ({"target": "utterance", "text": "x", "word": "apple", "particle": "wa"},
     "unknown particle 'wa' (known: yo, ne, ka)"),
])
def test_a_correction_naming_an_unknown_name_lists_the_known(fields: dict[str, str],
                                                            message: str) -> None:
    cursor = _cursor(perception(1, "apple", 1), utterance(1, "apple", "apple", "yo", 2))
    with pytest.raises(WorldError) as info:
        advance(cursor, Correction(seq=5, turn=1, **fields), WORLD)  # type: ignore[arg-type]
    assert str(info.value) == message


def test_a_derived_event_before_any_input_is_kept() -> None:
    stray = Decision(seq=0, turn=0, object="apple", word="apple", particle="yo", blocks={},
                     motion="nod", speech="none")
    first = Perception(seq=1, turn=1, object="apple", source="simulated")
    assert list(without_undone([stray, first])) == [stray, first]


def test_nothing_comes_after_the_session_end() -> None:
    ended = _cursor(SessionEnd(seq=1, turn=0, reason="completed", turns=0))
    assert _error(ended, perception(1, "apple", 2)) == (
        "perception at turn 1 (seq 2): the session has already ended")


def test_an_utterance_of_another_turn_finds_no_perception() -> None:
    open_turn = _cursor(perception(1, "apple", 1))
    assert _error(open_turn, utterance(2, "apple", "apple", "yo", 2)) == (
        "utterance at turn 2 (seq 2): no perception opened this turn")


@pytest.mark.parametrize(("word", "particle", "message"), [
    ("pear", "yo", "unknown content word 'pear' (known: apple, banana, tasty)"),
    ("apple", "wa", "unknown particle 'wa' (known: yo, ne, ka)")])
def test_an_utterance_naming_an_unknown_name_lists_the_known(word: str, particle: str,
                                                            message: str) -> None:
    bad = Utterance(seq=2, turn=1, text="x", word=word, particle=particle, label="no")
    with pytest.raises(WorldError) as info:
        advance(_cursor(perception(1, "apple", 1)), bad, WORLD)
    assert str(info.value) == message


@pytest.mark.parametrize(("turn", "message"), [
    (2, "no reward to undo (a reward can be undone once, before the next perception)"),
    (0, "the next turn has begun; a reward can only be undone before the next perception")])
def test_an_undo_of_another_turn_is_refused(turn: int, message: str) -> None:
    rewarded = _cursor(perception(1, "apple", 1), utterance(1, "apple", "apple", "yo", 2),
                       reward(1, 1, 4))
    assert _error(rewarded, Undo(seq=9, turn=turn, undone_seq=4)) == (
        f"undo at turn {turn} (seq 9): {message}")
    advance(rewarded, Undo(seq=9, turn=1, undone_seq=4), WORLD)  # its own turn: accepted


def test_an_empty_stream_has_no_session_start() -> None:
    with pytest.raises(ProtocolError) as info:
        require_start(None)
    assert str(info.value) == "empty stream: a recording starts with a session start"


def test_a_second_start_and_a_derived_event_are_not_inputs() -> None:
    second = msgspec.structs.replace(start("stepwise"), seq=1)
    assert _error(START, second) == (
        "session_start at turn 0 (seq 1): a second session start inside a session")
    derived = Decision(seq=3, turn=1, object="apple", word="apple", particle="yo", blocks={},
                       motion="nod", speech="none")
    assert _error(_cursor(perception(1, "apple", 1)), derived) == (
        "decision at turn 1 (seq 3): a derived event is not an input of a learner")


def test_a_correction_with_no_open_turn_is_refused_before_its_names_are_read() -> None:
    """No turn is open: that is the refusal, even when the correction also names an
    object the world does not know."""
    c = Correction(seq=1, turn=1, target="perception", object="pear")
    assert _error(START, c) == "correction at turn 1 (seq 1): no open turn to correct"
