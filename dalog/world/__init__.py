"""What is talked about and how a turn goes: the world, the lexicon, the turn protocol.

Holds: :mod:`.names` (the world's objects, words and particles, the label of an
utterance, the checks of a name; re-exported here, so ``dalog.world.label`` is the public
path), :mod:`.lexicon` (parsing what a person says, romaji, kana or English, into word and
particle; the surface forms a simulated teacher says), :mod:`.protocol` (the turn
protocol, one state machine that the learners, the live session and the reader's stream
check share).

May import: :mod:`dalog.events`, :mod:`dalog.errors`.
"""

from __future__ import annotations

from dalog.world._names import DEFAULT_WORLD_FILE as DEFAULT_WORLD_FILE
from dalog.world._names import check_object as check_object
from dalog.world._names import check_particle as check_particle
from dalog.world._names import check_word as check_word
from dalog.world._names import check_world as check_world
from dalog.world._names import default_world as default_world
from dalog.world._names import label as label
from dalog.world._names import load_world as load_world
from dalog.world._names import pairs as pairs
from dalog.world._names import parse_world as parse_world

__all__ = [
    # the world
    "DEFAULT_WORLD_FILE",
    "check_world",
    "parse_world",
    "default_world",
    "load_world",
    "label",
    "check_object",
    "check_word",
    "check_particle",
    "pairs",
]
