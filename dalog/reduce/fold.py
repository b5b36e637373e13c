"""Re-reduction: fold a recording's inputs through a learner to (re-)derive the rest.

Pure: no I/O, no clock. The MCAP adapter and the CLI feed events in and write events out.

* :func:`derive` takes any recorded stream (SessionStart first, then the inputs,
  optionally with the recorded derived events interleaved) and yields the complete new
  stream: the (possibly changed) SessionStart, each input followed by its freshly derived
  events, all renumbered ``seq`` 0, 1, 2, ... Recorded derived events are dropped, except
  that under ``forced=True`` the recorded Decision following an input is the source of the
  choices kept in teacher-forced mode (docs/MODEL.md, "Re-reduction").
* :func:`derive_with_report` also returns, per decision whose blocks' own draws would have
  chosen otherwise than the (kept) action, a :class:`Divergence`. :func:`derive_groups`
  is the same re-reduction one input at a time (the input, its derived events, where it
  was in the recording), for consumers that attach something to each input (the replay
  gives derived events their input's log time).
* :func:`fold` steps a start and its inputs and returns the derived events with the
  inputs' own seq numbers (CONTRACTS.md), so a recording's fold equals its derived events.

Decisions where docs/MODEL.md is silent:

* ``learner``/``params``/``seed`` all None: the SessionStart is kept as recorded (only
  ``seq`` renumbered), so an unchanged re-reduction reproduces the recording exactly.
  Otherwise ``params`` are overrides merged onto the recorded parameters when the learner
  is unchanged, onto the new learner's defaults when it changes; the new SessionStart
  spells out every parameter. Its other fields (dalog_version included) are kept.
* Under ``forced=True`` every Decision needs a recorded Decision between its input and the
  next input (else ProtocolError); the first one there is used.
* Errors name the recorded (input) ``seq``, so they can be found in the file.
* An Undo names the seq of the Reward it takes back; when the stream is renumbered, its
  ``undone_seq`` follows that Reward's new seq.
* Under ``forced=True``, a stream whose very last event is an input that needed a
  decision (an Utterance, or a Correction after it) and has none is a recording cut
  between the utterance and its decision (a killed session: the decision was never sent):
  that open input is left out and named in :attr:`Tally.open_input`, instead of failing.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from typing import Any, Final

import msgspec

from dalog.events import (
    EVENT_TYPES,
    INPUT_TYPES,
    Decision,
    DerivedEvent,
    Event,
    Reward,
    SessionStart,
    Undo,
    is_input,
)
from dalog.learners import check_seed, get
from dalog.learners.base import Learner, MissingForcedError, missing_forced
from dalog.learners.params import params_of
from dalog.world.protocol import require_start


class Divergence(msgspec.Struct, frozen=True):
    """On ``turn`` (decision ``attempt``), ``blocks``' own draws would have chosen otherwise."""

    turn: int
    attempt: int
    blocks: tuple[str, ...]


class DivergenceReport(msgspec.Struct, frozen=True):
    """Every divergence of a re-reduction, and how many decisions there were."""

    decisions: int
    divergences: tuple[Divergence, ...]

    @property
    def count(self) -> int:
        """Number of decisions with at least one divergent block."""
        return len(self.divergences)

    @property
    def first_turn(self) -> int | None:
        """Turn of the first divergence (None: none)."""
        return self.divergences[0].turn if self.divergences else None

    def by_block(self) -> dict[str, int]:
        """Number of divergent decisions per block."""
        out: dict[str, int] = {}
        for d in self.divergences:
            for b in d.blocks:
                out[b] = out.get(b, 0) + 1
        return out


def _new_start(start: SessionStart, learner: str | None, params: Mapping[str, Any] | None,
               seed: int | None) -> SessionStart:
    if learner is None and params is None and seed is None:
        return start if start.seq == 0 else msgspec.structs.replace(start, seq=0)
    name = start.learner if learner is None else learner
    ptype = get(name).params_type
    if name == start.learner and params is None:
        new_params = dict(start.params)
    else:
        base: dict[str, Any] = dict(start.params) if name == start.learner else {}
        base.update(params or {})
        new_params = params_of(ptype, base).to_dict()
    return msgspec.structs.replace(
        start, seq=0, learner=name, params=new_params,
        seed=start.seed if seed is None else check_seed(seed, "--seed"))


#: One input of the re-reduced stream: the (renumbered) input, its freshly derived events,
#: and the input's index in the recorded stream (0: the SessionStart).
Group = tuple[Event, tuple[DerivedEvent, ...], int]

_INPUTS: Final = frozenset(INPUT_TYPES)
_KNOWN: Final = frozenset(EVENT_TYPES)
_replace = msgspec.structs.replace


class Tally:
    """Collects the divergences of :func:`derive_groups` while its groups are consumed."""

    __slots__ = ("decisions", "divergences", "open_input")

    def __init__(self) -> None:
        self.decisions = 0
        self.divergences: list[Divergence] = []
        #: the last input, left out of a forced re-reduction: the stream ends before the
        #: decision it needed (None: nothing left out)
        self.open_input: Event | None = None

    def report(self) -> DivergenceReport:
        """The report so far (complete once the groups are exhausted)."""
        return DivergenceReport(decisions=self.decisions, divergences=tuple(self.divergences))


def _groups(events: Iterable[Event], learner: str | None, params: Mapping[str, Any] | None,
            seed: int | None, forced: bool, tally: Tally | None) -> Iterator[Group]:
    """The re-reduced stream, one :data:`Group` per input (the new start first, with none).

    ``tally``: where the divergences go (None: not computed).
    """
    it = iter(events)
    start = _new_start(require_start(next(it, None)), learner, params, seed)
    lrn: Learner[Any] = get(start.learner)
    state = lrn.init(start)
    lparams = lrn.params_of(state)
    step = lrn.step
    divergences = lrn.divergences
    inputs, known = _INPUTS, _KNOWN
    yield start, (), 0
    n = 1
    pending: Event | None = None
    pos = 0
    recorded: Decision | None = None
    trailing = 0  # events after the pending input
    reward = (-1, -1)  # the last Reward's recorded and new seq

    def run(ev: Event, rec: Decision | None, pos: int) -> Group:
        nonlocal state, n, reward
        state, derived = step(state, ev, rec if forced else None)
        if (forced and rec is None) or tally is not None:
            for d in derived:
                if isinstance(d, Decision):
                    if forced and rec is None:
                        raise missing_forced(ev)
                    if tally is not None:
                        tally.decisions += 1
                        blocks = divergences(d, lparams)
                        if blocks:
                            tally.divergences.append(
                                Divergence(turn=d.turn, attempt=d.attempt, blocks=blocks))
        cls = type(ev)
        if cls is Reward:
            reward = (ev.seq, n)
        elif isinstance(ev, Undo) and ev.undone_seq == reward[0] != reward[1]:
            ev = _replace(ev, undone_seq=reward[1])
        if ev.seq != n:
            ev = _replace(ev, seq=n)
            derived = tuple(_replace(d, seq=n + 1 + k) for k, d in enumerate(derived))
        n += 1 + len(derived)
        return ev, derived, pos

    for i, ev in enumerate(it, 1):
        cls = type(ev)
        if cls in inputs or (cls not in known and is_input(ev)):
            if pending is not None:
                yield run(pending, recorded, pos)
            pending, recorded, pos, trailing = ev, None, i, 0
        else:
            trailing += 1
            if forced and recorded is None and isinstance(ev, Decision):
                recorded = ev
    if pending is not None:
        try:
            group = run(pending, recorded, pos)
        except MissingForcedError:
            if trailing or tally is None:
                raise
            tally.open_input = pending  # cut between the input and its decision
            return
        yield group


def _flat(groups: Iterator[Group]) -> Iterator[Event]:
    for ev, derived, _ in groups:
        yield ev
        yield from derived


def derive(events: Iterable[Event], *, learner: str | None = None,
           params: Mapping[str, Any] | None = None, seed: int | None = None,
           forced: bool = False) -> Iterator[Event]:
    """The re-reduced stream of a recording: new start, inputs, freshly derived events."""
    return _flat(_groups(events, learner, params, seed, forced, None))


def derive_groups(events: Iterable[Event], *, learner: str | None = None,
                  params: Mapping[str, Any] | None = None, seed: int | None = None,
                  forced: bool = False) -> tuple[Iterator[Group], Tally]:
    """:func:`derive` one :data:`Group` per input (lazy), and the tally of its divergences
    (:meth:`Tally.report` is complete once the groups are exhausted)."""
    tally = Tally()
    return _groups(events, learner, params, seed, forced, tally), tally


def derive_with_report(events: Iterable[Event], *, learner: str | None = None,
                       params: Mapping[str, Any] | None = None, seed: int | None = None,
                       forced: bool = False) -> tuple[list[Event], DivergenceReport]:
    """:func:`derive` as a list, with the report of every decision's divergences."""
    groups, tally = derive_groups(events, learner=learner, params=params, seed=seed,
                                  forced=forced)
    stream: list[Event] = []
    append, extend = stream.append, stream.extend
    for ev, derived, _ in groups:
        append(ev)
        extend(derived)
    return stream, tally.report()


def fold(start: SessionStart, inputs: Iterable[Event]) -> list[DerivedEvent]:
    """Derived events of ``inputs`` after ``start`` (derived events among them skipped).

    Seq numbers follow the inputs' own (CONTRACTS.md), so folding a recording's inputs
    reproduces its derived events exactly.
    """
    lrn: Learner[Any] = get(start.learner)
    state = lrn.init(start)
    out: list[DerivedEvent] = []
    for ev in inputs:
        if not is_input(ev):
            continue
        state, derived = lrn.step(state, ev)
        out.extend(derived)
    return out
