"""A corpus of recordings that break the recording protocol, one rule each.

Each is a real recording (``recordings/tightening-stepwise.mcap``, cut to its first
turns) with one change, renumbered so that only the named rule breaks; every file is
valid MCAP with valid messages, so only the meaning check can refuse it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Final

import msgspec

from dalog import events as ev
from dalog.mcap import read_events, write_recording

ROOT: Final = Path(__file__).resolve().parents[1]
SOURCE: Final = ROOT / "recordings" / "tightening-stepwise.mcap"
TURNS: Final = 8

Events = list[ev.Event]


def base() -> Events:
    """The first :data:`TURNS` turns of the source recording and its session end."""
    events = list(read_events(SOURCE))
    kept = [e for e in events if e.turn <= TURNS and not isinstance(e, ev.SessionEnd)]
    return [*kept, ev.SessionEnd(seq=0, turn=TURNS, reason="completed", turns=TURNS)]


def _index(events: Events, cls: type[ev.Event], turn: int) -> int:
    return next(i for i, e in enumerate(events) if type(e) is cls and e.turn == turn)


def _reward_before_decision(events: Events) -> Events:
    d, r = _index(events, ev.Decision, 3), _index(events, ev.Reward, 3)
    events.insert(d, events.pop(r))
    return events


def _unknown_particle(events: Events) -> Events:
    u = _index(events, ev.Utterance, 4)
    events[u] = msgspec.structs.replace(events[u], particle="zo")
    return events


def _two_session_starts(events: Events) -> Events:
    events.insert(_index(events, ev.Perception, 5), events[0])
    return events


def _alpha_5(events: Events) -> Events:
    start = events[0]
    assert isinstance(start, ev.SessionStart)
    events[0] = msgspec.structs.replace(start, params={**start.params, "alpha": 5.0})
    return events


def _turn_backwards(events: Events) -> Events:
    first = _index(events, ev.Perception, 6)
    last = _index(events, ev.Perception, 7)
    events[first:last] = [msgspec.structs.replace(e, turn=4) for e in events[first:last]]
    return events


def _undo_out_of_place(events: Events) -> Events:
    p = _index(events, ev.Perception, 5)
    reward = events[_index(events, ev.Reward, 4)]
    events.insert(p + 1, ev.Undo(seq=0, turn=5, undone_seq=reward.seq))
    return events


def _derived_before_start(events: Events) -> Events:
    events.insert(0, events[_index(events, ev.Decision, 1)])
    return events


def _after_the_end(events: Events) -> Events:
    end = events.pop()
    events.insert(_index(events, ev.Perception, 8), end)
    return events


def _no_decision(events: Events) -> Events:
    del events[_index(events, ev.Decision, 2)]
    return events


#: rule broken -> how the base recording is changed to break it
VIOLATIONS: Final[dict[str, Callable[[Events], Events]]] = {
    "reward-before-decision": _reward_before_decision,
    "unknown-particle": _unknown_particle,
    "two-session-starts": _two_session_starts,
    "alpha-5": _alpha_5,
    "turn-backwards": _turn_backwards,
    "undo-out-of-place": _undo_out_of_place,
    "derived-before-start": _derived_before_start,
    "event-after-end": _after_the_end,
    "utterance-without-decision": _no_decision,
}


def write(path: Path, events: Events) -> Path:
    """``events`` renumbered (seq 0, 1, ...) written as a finished recording at ``path``."""
    renumbered = [msgspec.structs.replace(e, seq=i) for i, e in enumerate(events)]
    write_recording(path, [(e, 10**9 * (i + 1)) for i, e in enumerate(renumbered)])
    return path


def corpus(folder: Path) -> dict[str, Path]:
    """Every violation of :data:`VIOLATIONS` as ``folder/NAME.mcap`` (and the valid base
    as ``folder/valid.mcap``)."""
    folder.mkdir(parents=True, exist_ok=True)
    out = {name: write(folder / f"{name}.mcap", change(base()))
           for name, change in VIOLATIONS.items()}
    out["valid"] = write(folder / "valid.mcap", base())
    return out
