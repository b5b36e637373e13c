"""What every registered learner must do, run for each one in ``dalog.learners.names()``.

A new learner is tested by registering it: these tests take the registry, not a list of
names. Protects, per learner:

* **pure**: ``step`` changes nothing it was given (the state, the event) and reads no
  clock or global randomness: the same inputs give the same events, run after run;
* **its own recording re-derives exactly**: re-reducing a session it made, unforced, gives
  the recording back event for event (``dalog verify``), and teacher-forced with its own
  parameters has no divergence;
* **divergences are seen**: a recorded decision whose motion was changed is a divergence
  of the forced re-reduction at that turn (a ``divergences()`` that found nothing would
  pass the two tests above);
* **the batch kernel equals the scalar learner** for every parameter set, every number
  (``dalog sweep`` relies on it); every registered learner has a kernel.
"""

from __future__ import annotations

import copy
from typing import Any

import msgspec
import pytest

from dalog.events import Decision, Event, is_input
from dalog.learners import get, names
from dalog.learners.batch import KERNELS, ParamSets, reduce_batch
from dalog.reduce import derive, derive_with_report

from scripted import NoWithYoTeacher, run_closed_loop, state_before
from test_batch import assert_matches_scalar

#: Per learner, a few parameter sets for the batch check (the recorded one among them).
GRIDS = {"stepwise": {"alpha": [0.05, 0.1, 0.3], "split_threshold": [0.6, 0.8]},
         "switching": {"alpha": [0.05, 0.1, 0.3], "recall_threshold": [0.3, 0.6]}}


@pytest.fixture(params=names())
def learner(request: pytest.FixtureRequest) -> str:
    name: str = request.param
    return name


def _session(learner: str, seed: int = 3, turns: int = 60) -> list[Event]:
    events, _ = run_closed_loop(learner, NoWithYoTeacher(no_rate=0.5), seed, turns)
    return events


def test_step_changes_nothing_it_was_given_and_is_deterministic(learner: str) -> None:
    lrn = get(learner)
    events = _session(learner)
    state: Any = lrn.init(events[0])
    derived: list[Event] = []
    for event in events[1:]:
        if not is_input(event):
            continue
        before_state, before_event = copy.deepcopy(state), copy.deepcopy(event)
        new, out = lrn.step(state, event)
        assert msgspec.to_builtins(state) == msgspec.to_builtins(before_state)
        assert event == before_event
        state = new
        derived.extend(out)
    assert derived == [e for e in events[1:] if not is_input(e)]
    assert _session(learner) == events  # the same session again, event for event


def test_its_own_recording_re_derives_exactly(learner: str) -> None:
    events = _session(learner)
    assert list(derive(events)) == events
    forced, report = derive_with_report(events, forced=True)
    assert forced == events
    assert report.count == 0 and report.decisions == sum(isinstance(e, Decision)
                                                         for e in events)


def test_a_changed_recorded_motion_is_a_divergence_at_its_turn(learner: str) -> None:
    events = _session(learner)
    decisions = [i for i, e in enumerate(events) if isinstance(e, Decision)]
    i = decisions[len(decisions) // 2]
    d = events[i]
    assert isinstance(d, Decision)
    other = next(m for m in ("nod", "shake", "none") if m != d.motion)
    block = "motion" if "motion" in d.blocks else None
    blocks = dict(d.blocks)
    if block is not None:
        blocks[block] = msgspec.structs.replace(d.blocks[block], action=other)
    changed = [*events[:i], msgspec.structs.replace(d, motion=other, blocks=blocks),
               *events[i + 1:]]
    _, report = derive_with_report(changed, forced=True)
    assert report.count >= 1
    assert report.first_turn == d.turn


def test_every_registered_learner_has_a_batch_kernel() -> None:
    assert set(KERNELS) == set(names())


def test_the_batch_kernel_equals_the_scalar_learner(learner: str) -> None:
    events = _session(learner)
    start = events[0]
    ps = ParamSets.from_grid(learner, start.params, GRIDS[learner])  # type: ignore[attr-defined]
    res = reduce_batch(events, ps, history=True)
    assert_matches_scalar(events, ps, res)


@pytest.mark.parametrize("change", ["turn", "object", "word", "particle"])
def test_a_forced_decision_that_does_not_answer_its_input_is_refused(learner: str,
                                                                     change: str) -> None:
    """Teacher-forced: the recorded decision must be of the same turn and name the same
    (corrected) object, word and particle as the input it follows; any one of them
    differing is a ProtocolError naming the input."""
    from dalog.errors import ProtocolError

    events = _session(learner)
    i = next(i for i, e in enumerate(events) if isinstance(e, Decision) and e.turn > 3)
    d = events[i]
    assert isinstance(d, Decision)
    other = {"turn": d.turn + 1,
             "object": next(o for o in ("apple", "banana") if o != d.object),
             "word": next(w for w in ("apple", "banana", "tasty") if w != d.word),
             "particle": next(p for p in ("yo", "ne", "ka") if p != d.particle)}[change]
    lrn = get(learner)
    state = state_before(events, i - 1)
    utterance = events[i - 1]
    assert is_input(utterance)
    with pytest.raises(ProtocolError, match="forced decision"):
        lrn.step(state, utterance, forced=msgspec.structs.replace(d, **{change: other}))
    lrn.step(state, utterance, forced=d)  # the decision itself is accepted
