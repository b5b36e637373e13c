"""The world of an interaction as data: objects, content words, particles, true pairs.

The default world (``dalog/data/world.json``) is the paper's: apple and banana; the words
apple, banana and tasty; the particles yo, ne and ka; every object is itself and tasty. A
lab can pass another world file to run the same learners on another vocabulary.
"""

from __future__ import annotations

from functools import cache
from importlib import resources
from pathlib import Path

import msgspec

from dalog.errors import WorldError
from dalog.events import Label, Pair, World
from dalog.run.inputs import read_input

DEFAULT_WORLD_FILE = "world.json"


def _validate(world: World, where: str) -> World:
    for field in ("objects", "words", "particles"):
        names: tuple[str, ...] = getattr(world, field)
        if not names:
            raise WorldError(f"{where}: world field '{field}' is empty")
        if len(set(names)) != len(names):
            raise WorldError(f"{where}: world field '{field}' repeats a name: {list(names)}")
    for pair in world.true_pairs:
        if pair.object not in world.objects or pair.word not in world.words:
            raise WorldError(
                f"{where}: true pair ({pair.object}, {pair.word}) names an unknown object or word"
            )
    return world


def check_world(world: World, where: str) -> World:
    """``world`` if its names are valid (none empty or repeated, true pairs of known names),
    else a WorldError naming ``where`` (a recording's world is checked on reading)."""
    return _validate(world, where)


def parse_world(data: bytes, where: str = "<world>") -> World:
    """Decode and validate a world from JSON bytes."""
    try:
        world = msgspec.json.decode(data, type=World)
    except (msgspec.ValidationError, msgspec.DecodeError) as exc:
        raise WorldError(f"{where}: not a valid world file: {exc}") from None
    return _validate(world, where)


@cache
def default_world() -> World:
    """The world shipped with dalog (the paper's)."""
    data = resources.files("dalog").joinpath("data", DEFAULT_WORLD_FILE).read_bytes()
    return parse_world(data, f"dalog/data/{DEFAULT_WORLD_FILE}")


def load_world(path: str | Path | None = None) -> World:
    """The world in ``path``, or the default world when ``path`` is None."""
    if path is None:
        return default_world()
    p = Path(path)
    return parse_world(read_input(p, "world", WorldError), str(p))


@cache
def _true_set(world: World) -> frozenset[tuple[str, str]]:
    return frozenset((p.object, p.word) for p in world.true_pairs)


def label(world: World, obj: str, word: str) -> Label:
    """Ground truth: ``"yes"`` when ``word`` is true of ``obj`` in ``world``, else ``"no"``."""
    return "yes" if (obj, word) in _true_set(world) else "no"


def check_object(world: World, obj: str) -> str:
    """``obj`` if the world knows it; else a WorldError listing the known objects."""
    if obj not in world.objects:
        raise WorldError(f"unknown object '{obj}' (known: {', '.join(world.objects)})")
    return obj


def check_word(world: World, word: str) -> str:
    if word not in world.words:
        raise WorldError(f"unknown content word '{word}' (known: {', '.join(world.words)})")
    return word


def check_particle(world: World, particle: str) -> str:
    if particle not in world.particles:
        raise WorldError(f"unknown particle '{particle}' (known: {', '.join(world.particles)})")
    return particle


def pairs(world: World) -> tuple[Pair, ...]:
    """Every (object, word) combination, objects outer, in world order."""
    return tuple(Pair(object=o, word=w) for o in world.objects for w in world.words)
