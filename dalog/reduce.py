"""Re-reduction: fold a recording's inputs through a learner to (re-)derive the rest.

Pure: no I/O, no clock. The MCAP adapter and the CLI feed events in and write events out.

* :func:`derive` takes any recorded stream (SessionStart first, then the inputs,
  optionally with the recorded derived events interleaved) and yields the complete new
  stream: the (possibly changed) SessionStart, each input followed by its freshly derived
  events, all renumbered ``seq`` 0, 1, 2, ... Recorded derived events are dropped, except
  that under ``forced=True`` the recorded Decision following an input is the source of the
  choices kept in teacher-forced mode (MODEL.md, last section).
* :func:`derive_with_report` also returns, per decision whose blocks' own draws would have
  chosen otherwise than the (kept) action, a :class:`Divergence`.
* :func:`fold` steps a start and its inputs and returns the derived events with the
  inputs' own seq numbers (CONTRACTS.md), so a recording's fold equals its derived events.

Decisions where MODEL.md is silent:

* ``learner``/``params``/``seed`` all None: the SessionStart is kept as recorded (only
  ``seq`` renumbered), so an unchanged re-reduction reproduces the recording exactly.
  Otherwise ``params`` are overrides merged onto the recorded parameters when the learner
  is unchanged, onto the new learner's defaults when it changes; the new SessionStart
  spells out every parameter. Its other fields (dalog_version included) are kept.
* Under ``forced=True`` every Decision needs a recorded Decision between its input and the
  next input (else ProtocolError); the first one there is used.
* Errors name the recorded (input) ``seq``, so they can be found in the file.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from typing import Any

import msgspec

from dalog.events import Decision, DerivedEvent, Event, SessionStart, is_input
from dalog.learners import get
from dalog.learners.base import Learner, missing_forced
from dalog.learners.params import params_of
from dalog.protocol import require_start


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
        seed=start.seed if seed is None else seed)


def _derive(events: Iterable[Event], learner: str | None, params: Mapping[str, Any] | None,
            seed: int | None, forced: bool, report: list[Divergence] | None,
            counter: list[int]) -> Iterator[Event]:
    it = iter(events)
    start = _new_start(require_start(next(it, None)), learner, params, seed)
    lrn: Learner[Any] = get(start.learner)
    state = lrn.init(start)
    lparams = lrn.params_of(state)
    yield start
    n = 1
    pending: Event | None = None
    recorded: Decision | None = None

    def run(ev: Event, rec: Decision | None) -> Iterator[Event]:
        nonlocal state, n
        state, derived = lrn.step(state, ev, rec if forced else None)
        if forced and rec is None and any(isinstance(d, Decision) for d in derived):
            raise missing_forced(ev)
        if ev.seq != n:
            ev = msgspec.structs.replace(ev, seq=n)
            derived = tuple(msgspec.structs.replace(d, seq=n + 1 + k)
                            for k, d in enumerate(derived))
        yield ev
        yield from derived
        n += 1 + len(derived)
        if report is not None:
            for d in derived:
                if isinstance(d, Decision):
                    counter[0] += 1
                    blocks = lrn.divergences(d, lparams)
                    if blocks:
                        report.append(Divergence(turn=d.turn, attempt=d.attempt, blocks=blocks))

    for ev in it:
        if is_input(ev):
            if pending is not None:
                yield from run(pending, recorded)
            pending, recorded = ev, None
        elif forced and recorded is None and isinstance(ev, Decision):
            recorded = ev
    if pending is not None:
        yield from run(pending, recorded)


def derive(events: Iterable[Event], *, learner: str | None = None,
           params: Mapping[str, Any] | None = None, seed: int | None = None,
           forced: bool = False) -> Iterator[Event]:
    """The re-reduced stream of a recording: new start, inputs, freshly derived events."""
    return _derive(events, learner, params, seed, forced, None, [0])


def derive_with_report(events: Iterable[Event], *, learner: str | None = None,
                       params: Mapping[str, Any] | None = None, seed: int | None = None,
                       forced: bool = False) -> tuple[list[Event], DivergenceReport]:
    """:func:`derive` as a list, with the report of every decision's divergences."""
    report: list[Divergence] = []
    counter = [0]
    stream = list(_derive(events, learner, params, seed, forced, report, counter))
    return stream, DivergenceReport(decisions=counter[0], divergences=tuple(report))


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
