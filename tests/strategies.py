"""Hypothesis strategies for every event of :mod:`dalog.events` (shared by the test suite).

Each strategy builds only *valid* events: names match ``[a-z][a-z0-9]*``, state keys join
names with ``_``, probabilities lie in [0, 1], draws in [0, 1), floats are finite, counts
are non-negative and below 2**53 (seeds, turns, seq), strings within their limits.
Other integers stay within int64 (JSON and MCAP tooling).

* :func:`events` - any single event of any type;
* :func:`event_of` - any event of one given type (``event_of(ev.Decision)``);
* :func:`event_streams` - lists of events that start with a SessionStart and whose ``seq``
  strictly increases (not necessarily by 1);
* :func:`timed_streams` - the same with non-decreasing log times in ns, ready for
  ``write_recording``.
"""

from __future__ import annotations

from typing import Any

import msgspec
from hypothesis import strategies as st

from dalog import events as ev

INT64 = 2**63 - 1

names = st.from_regex(r"\A[a-z][a-z0-9]{0,6}\Z")
state_keys = st.lists(names, min_size=1, max_size=3).map("_".join)
probabilities = st.floats(min_value=0.0, max_value=1.0, allow_nan=False)
draws = st.floats(min_value=0.0, max_value=1.0, exclude_max=True, allow_nan=False)
finite_floats = st.floats(allow_nan=False, allow_infinity=False)
counts = st.integers(min_value=0, max_value=ev.MAX_SAFE_INT)
small_counts = st.integers(min_value=0, max_value=10_000)
labels: st.SearchStrategy[ev.Label] = st.sampled_from(["yes", "no"])
texts = st.text(max_size=20)

param_values: st.SearchStrategy[ev.ParamValue] = st.one_of(
    st.booleans(), st.integers(min_value=-INT64, max_value=INT64), finite_floats, texts)
json_values: st.SearchStrategy[Any] = st.recursive(
    st.none() | st.booleans() | st.integers(min_value=-INT64, max_value=INT64)
    | finite_floats | texts,
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(texts, inner, max_size=3),
    max_leaves=8)


def _name_tuple(min_size: int = 0) -> st.SearchStrategy[tuple[str, ...]]:
    return st.lists(names, min_size=min_size, max_size=4, unique=True).map(tuple)


pairs = st.builds(ev.Pair, object=names, word=names)
worlds = st.builds(
    ev.World, name=texts, objects=_name_tuple(1), words=_name_tuple(1),
    particles=_name_tuple(1), true_pairs=st.lists(pairs, max_size=4).map(tuple))
block_choices = st.builds(
    ev.BlockChoice, state=state_keys, action=names,
    probabilities=st.dictionaries(names, probabilities, max_size=4), draw=draws)
action_values = st.builds(ev.ActionValue, q=finite_floats, p=probabilities)


def _event(cls: type[ev.Event], **fields: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    return st.builds(cls, seq=counts, turn=counts, **fields)


_STRATEGIES: dict[type[ev.Event], st.SearchStrategy[Any]] = {
    ev.SessionStart: _event(
        ev.SessionStart, learner=names,
        params=st.dictionaries(st.from_regex(r"\A[a-z][a-z0-9_]{0,8}\Z"), param_values,
                               max_size=4),
        seed=counts, rng=st.sampled_from(["dalog.rng.v1", "dalog.rng.v2"]), world=worlds,
        participant=texts,
        dalog_version=texts, experiment=texts, operator=texts, lexicon=texts,
        metadata=st.dictionaries(texts, json_values, max_size=3),
        schema_version=st.integers(min_value=0, max_value=1000)),
    ev.Perception: _event(
        ev.Perception, object=names, source=st.sampled_from(["camera", "operator", "simulated"]),
        confidence=st.none() | probabilities),
    ev.Utterance: _event(ev.Utterance, text=texts, word=names, particle=names, label=labels),
    ev.Reward: _event(
        ev.Reward, value=st.sampled_from([1, -1]), judged_turn=counts,
        latency_s=st.none() | st.floats(min_value=0.0, allow_nan=False, allow_infinity=False)),
    ev.Correction: _event(
        ev.Correction, target=st.sampled_from(["perception", "utterance"]),
        object=st.none() | names, text=st.none() | texts, word=st.none() | names,
        particle=st.none() | names, label=st.none() | labels, reason=texts),
    ev.Undo: _event(ev.Undo, undone_seq=counts, reason=texts),
    ev.SessionEnd: _event(
        ev.SessionEnd, reason=st.sampled_from(["completed", "operator_quit", "interrupted"]),
        turns=counts),
    ev.Decision: _event(
        ev.Decision, object=names, word=names, particle=names,
        blocks=st.dictionaries(names, block_choices, max_size=3), motion=names, speech=names,
        belief=st.none() | labels, recall_probability=st.none() | probabilities,
        verified=st.none() | st.booleans(), attempt=small_counts),
    ev.QSnapshot: _event(
        ev.QSnapshot, block=names,
        states=st.dictionaries(state_keys, st.dictionaries(names, action_values, max_size=3),
                               max_size=4)),
    ev.StateSplit: _event(
        ev.StateSplit, block=names, parent=state_keys,
        children=st.lists(state_keys, max_size=3).map(tuple), action=names,
        probability=probabilities),
    ev.PolicyChange: _event(ev.PolicyChange, policy=names, old=texts, new=texts, reason=texts),
}
assert set(_STRATEGIES) == set(ev.EVENT_TYPES), "a new event type needs a strategy here"


def event_of(cls: type[ev.Event]) -> st.SearchStrategy[ev.Event]:
    """Any valid event of type ``cls``."""
    return _STRATEGIES[cls]


def events() -> st.SearchStrategy[ev.Event]:
    """Any valid event of any type."""
    return st.one_of([_STRATEGIES[cls] for cls in ev.EVENT_TYPES])


@st.composite
def event_streams(draw: st.DrawFn, max_size: int = 12) -> list[ev.Event]:
    """A SessionStart followed by any events, with strictly increasing ``seq``."""
    start = draw(_STRATEGIES[ev.SessionStart])
    rest = draw(st.lists(events(), max_size=max_size - 1))
    seq = draw(st.integers(min_value=0, max_value=1000))
    out: list[ev.Event] = []
    for event in [start, *rest]:
        out.append(msgspec.structs.replace(event, seq=seq))
        seq += draw(st.integers(min_value=1, max_value=3))
    return out


@st.composite
def timed_streams(draw: st.DrawFn, max_size: int = 12) -> list[tuple[ev.Event, int]]:
    """An :func:`event_streams` list with non-decreasing log times (ns)."""
    stream = draw(event_streams(max_size=max_size))
    t = draw(st.integers(min_value=0, max_value=2**62))
    out: list[tuple[ev.Event, int]] = []
    for event in stream:
        out.append((event, t))
        t += draw(st.integers(min_value=0, max_value=10**9))
    return out
