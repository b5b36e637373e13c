"""Re-reduction of recordings: replay with other parameters, verify, diff.

The pure part (:func:`replay_stream`, :func:`first_mismatch`, :func:`compare`) works on
event lists; the ``*_file`` functions read and write MCAP through :mod:`dalog.mcap_io`.

Decisions (where the issue is silent):

* ``replay`` is teacher-forced (docs/MODEL.md, "Re-reduction"): every choice the recording shows
  was made is kept, because the person's reward answered it; probabilities, Q values,
  verification, splits and policy changes are re-derived. Inputs keep their log times;
  derived events take the log time of their input, so the output has no wall clock and
  the same input and arguments give a byte-identical file.
* Replaying with another learner than the recorded one needs ``cross_learner=True``
  (``--cross-learner``): its choices cannot be kept block by block, so only the observable
  response (motion, speech) is kept and the new learner's hidden choices are its own.
* The provenance goes into the session start's ``metadata["replay"]``: source file name
  and SHA-256, learner/seed/parameters changed with their old values, dalog version. A
  replay of a replay keeps the older provenance under ``metadata["replay"]["previous"]``.
* ``verify`` re-reduces with the recorded learner, parameters and seed. An original
  recording (live or simulated) is re-reduced *unforced*: every derived event, chosen
  actions included, must come out identical, so a changed action is caught where it
  stands. A replay (its start has ``metadata["replay"]``) kept its source's choices, so it
  is re-reduced teacher-forced, as it was made. For an unfinished file, the recording
  must be a prefix of the re-reduction (its last turn may be cut).
"""

from __future__ import annotations

import contextlib
import gc
import hashlib
import operator
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import msgspec

import dalog
from dalog import events as ev
from dalog.errors import DalogError, FileFormatError, OutputExistsError, ParameterError
from dalog.learners import get as get_learner
from dalog.learners.params import params_of
from dalog.reduce import DivergenceReport, derive_groups

Timed = tuple[ev.Event, int]
_event = operator.itemgetter(0)


class ReplaySummary(msgspec.Struct, frozen=True):
    source: str
    learner: str
    turns: int
    changed: dict[str, dict[str, Any]]
    divergences: int
    first_divergence: int | None
    divergent_blocks: dict[str, int]
    splits_old: tuple[tuple[int, str, str], ...]
    splits_new: tuple[tuple[int, str, str], ...]
    #: (block, state, action) -> (old p, new p); None where a state exists in one only
    final: tuple[tuple[str, str, str, float | None, float | None], ...]


class Mismatch(msgspec.Struct, frozen=True):
    index: int
    turn: int
    topic: str
    field: str
    recorded: str
    recomputed: str

    def line(self) -> str:
        return (f"turn {self.turn}, {self.topic}, field '{self.field}': recorded "
                f"{self.recorded}, recomputed {self.recomputed}")


# ---------------------------------------------------------------------------- pure


def sha256_of(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _start_of(events: Sequence[ev.Event], where: str) -> ev.SessionStart:
    if not events or not isinstance(events[0], ev.SessionStart):
        raise FileFormatError(f"{where}: no session start at the beginning of the recording")
    return events[0]


def changed_parameters(old: ev.SessionStart, new: ev.SessionStart) -> dict[str, dict[str, Any]]:
    """What a replay changed: ``{name: {"old": ..., "new": ...}}`` (learner and seed too)."""
    out: dict[str, dict[str, Any]] = {}
    if old.learner != new.learner:
        out["learner"] = {"old": old.learner, "new": new.learner}
    if old.seed != new.seed:
        out["seed"] = {"old": old.seed, "new": new.seed}
    for k in sorted(set(old.params) | set(new.params)):
        if old.params.get(k) != new.params.get(k):
            out[k] = {"old": old.params.get(k), "new": new.params.get(k)}
    return out


def validate_overrides(learner: str, overrides: Mapping[str, str]) -> None:
    """Unknown names (listing the valid ones) and out-of-range values fail here."""
    params_of(get_learner(learner).params_type, dict(overrides))


def replay_stream(
    timed: Sequence[Timed], *, source: str, source_sha256: str,
    overrides: Mapping[str, str] | None = None, learner: str | None = None,
    seed: int | None = None, cross_learner: bool = False,
    old_last: dict[str, ev.QSnapshot] | None = None,
) -> tuple[list[Timed], ReplaySummary]:
    """The replayed stream (with log times) and its summary.

    ``old_last``: the source's last QSnapshot of each block, when ``timed`` was read
    without its snapshots (a replay re-derives them all, so it needs only these).
    """
    old_start = _start_of([timed[0][0]] if timed else [], source)
    if learner is not None and learner != old_start.learner and not cross_learner:
        raise ParameterError(
            f"{source} was recorded with learner '{old_start.learner}'; replaying it with "
            f"'{learner}' keeps only the observable response: add --cross-learner to confirm")
    new_learner = learner or old_start.learner
    if overrides:
        base = dict(old_start.params) if new_learner == old_start.learner else {}
        validate_overrides(new_learner, {**{k: str(v) for k, v in base.items()}, **overrides})
    same_learner = new_learner == old_start.learner
    if seed is None and old_start.seed > ev.MAX_SAFE_INT:
        raise ParameterError(
            f"{source}: its seed {old_start.seed} (a schema v1 recording) is above 2**53 - 1, "
            "which a v2 recording cannot hold (JSON readers such as Foxglove round it); "
            "give --seed to replay it with another seed ('dalog verify' still checks it)")
    with _gc_paused():
        # Teacher-forced in both cases: the new learner takes from each recorded decision
        # what it has (another learner's hidden choices are absent, so it draws its own).
        groups, tally = derive_groups(
            map(_event, timed), learner=learner, params=dict(overrides or {}) or None,
            seed=seed, forced=True)
        # The output with log times (inputs keep theirs, derived events take their
        # input's), and what the summary needs of it, in one pass.
        out: list[Timed] = []
        append = out.append
        rewards = 0
        splits_new: list[tuple[int, str, str]] = []
        last_new: dict[str, ev.QSnapshot] = {}
        for e, derived, pos in groups:
            t = timed[pos][1]
            append((e, t))
            if isinstance(e, ev.Reward):
                rewards += 1
            for d in derived:
                append((d, t))
                if isinstance(d, ev.QSnapshot):
                    last_new[d.block] = d
                elif isinstance(d, ev.StateSplit):
                    splits_new.append((d.turn, d.block, d.parent))
        old = _splits_and_last(map(_event, timed))
        if old_last is not None:
            old = (old[0], old_last)
    new_start = out[0][0]
    assert isinstance(new_start, ev.SessionStart)
    changed = changed_parameters(old_start, new_start)
    provenance: dict[str, Any] = {
        "source": Path(source).name, "source_sha256": source_sha256, "changed": changed,
        "dalog_version": dalog.__version__,
        "kept": "every recorded choice" if same_learner else "the observable response",
    }
    if "replay" in old_start.metadata:
        provenance["previous"] = old_start.metadata["replay"]
    new_start = msgspec.structs.replace(
        new_start, metadata={**old_start.metadata, "replay": provenance},
        schema_version=ev.SCHEMA_VERSION)
    out[0] = (new_start, out[0][1])
    return out, _summary(source, new_start.learner, rewards, changed, tally.report(),
                         old, (tuple(splits_new), last_new))


@contextlib.contextmanager
def _gc_paused() -> Iterator[None]:
    """No cyclic garbage collection inside (restored after, also on errors).

    A replay allocates a few hundred thousand small, acyclic objects (events, their dicts,
    the (event, time) pairs) that all stay alive until the file is written; every full
    collection the allocations trigger traverses all of them again: 2,000 turns, 70-130 ms
    of a 340-420 ms replay (more the more else lives in the process). Reference counting
    still frees everything that is dropped; nothing here forms cycles.
    """
    if not gc.isenabled():
        yield
        return
    gc.disable()
    try:
        yield
    finally:
        gc.enable()


def _splits(events: Iterable[ev.Event]) -> tuple[tuple[int, str, str], ...]:
    return tuple((e.turn, e.block, e.parent) for e in events if isinstance(e, ev.StateSplit))


def _splits_and_last(events: Iterable[ev.Event]) -> _SplitsAndLast:
    """:func:`_splits` and the last QSnapshot of each block (in order of first appearance)
    in one pass."""
    splits: list[tuple[int, str, str]] = []
    last: dict[str, ev.QSnapshot] = {}
    for e in events:
        if isinstance(e, ev.QSnapshot):
            last[e.block] = e
        elif isinstance(e, ev.StateSplit):
            splits.append((e.turn, e.block, e.parent))
    return tuple(splits), last


def _last_snapshots(events: Iterable[ev.Event]) -> dict[str, ev.QSnapshot]:
    last: dict[str, ev.QSnapshot] = {}
    for e in events:
        if isinstance(e, ev.QSnapshot):
            last[e.block] = e
    return last


def _probabilities(last: dict[str, ev.QSnapshot]) -> dict[tuple[str, str, str], float]:
    return {(b, s, a): av.p for b, snap in last.items() for s, acts in snap.states.items()
            for a, av in acts.items()}


def final_probabilities(events: Iterable[ev.Event]) -> dict[tuple[str, str, str], float]:
    return _probabilities(_last_snapshots(events))


def _compare_last(a: dict[str, ev.QSnapshot], b: dict[str, ev.QSnapshot]
                  ) -> tuple[tuple[str, str, str, float | None, float | None], ...]:
    fa, fb = _probabilities(a), _probabilities(b)
    keys = list(fa) + [k for k in fb if k not in fa]
    return tuple((*k, fa.get(k), fb.get(k)) for k in keys)


def compare_final(a: Iterable[ev.Event], b: Iterable[ev.Event]
                  ) -> tuple[tuple[str, str, str, float | None, float | None], ...]:
    return _compare_last(_last_snapshots(a), _last_snapshots(b))


def summarize_replay(source: str, old: Sequence[ev.Event], new: Sequence[ev.Event],
                     changed: dict[str, dict[str, Any]],
                     report: DivergenceReport) -> ReplaySummary:
    start = new[0]
    assert isinstance(start, ev.SessionStart)
    return _summary(source, start.learner, sum(isinstance(e, ev.Reward) for e in new),
                    changed, report, _splits_and_last(old), _splits_and_last(new))


_SplitsAndLast = tuple[tuple[tuple[int, str, str], ...], dict[str, ev.QSnapshot]]


def _summary(source: str, learner: str, turns: int, changed: dict[str, dict[str, Any]],
             report: DivergenceReport, old: _SplitsAndLast, new: _SplitsAndLast
             ) -> ReplaySummary:
    return ReplaySummary(
        source=source, learner=learner, turns=turns, changed=changed,
        divergences=report.count, first_divergence=report.first_turn,
        divergent_blocks=report.by_block(), splits_old=old[0], splits_new=new[0],
        final=_compare_last(old[1], new[1]))


def _first_field(a: Any, b: Any, path: str) -> tuple[str, Any, Any] | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in list(a) + [k for k in b if k not in a]:
            if k not in a or k not in b:
                return (f"{path}.{k}".lstrip("."), a.get(k, "<absent>"), b.get(k, "<absent>"))
            found = _first_field(a[k], b[k], f"{path}.{k}")
            if found:
                return found
        return None
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            found = _first_field(x, y, f"{path}[{i}]")
            if found:
                return found
        return None
    return None if a == b else (path.lstrip(".") or "<event>", a, b)


def event_mismatch(index: int, recorded: ev.Event | None,
                   recomputed: ev.Event | None) -> Mismatch | None:
    """Where two events differ (None when equal); either may be missing."""
    if recorded == recomputed:
        return None
    some = recorded if recorded is not None else recomputed
    assert some is not None
    topic = ev.TOPICS[type(some)]
    if recorded is None or recomputed is None or type(recorded) is not type(recomputed):
        return Mismatch(index=index, turn=some.turn, topic=topic, field="<event>",
                        recorded=_kind(recorded), recomputed=_kind(recomputed))
    found = _first_field(msgspec.to_builtins(recorded), msgspec.to_builtins(recomputed), "")
    assert found is not None
    field, a, b = found
    return Mismatch(index=index, turn=recorded.turn, topic=topic, field=field,
                    recorded=repr(a), recomputed=repr(b))


def _kind(e: ev.Event | None) -> str:
    return "nothing" if e is None else f"a {ev.kind_of(type(e))} event"


def first_mismatch(recorded: Sequence[ev.Event], recomputed: Sequence[ev.Event], *,
                   finished: bool) -> Mismatch | None:
    """The first difference between a recording and its re-reduction (None: identical).

    An unfinished recording must be a prefix of the re-reduction.
    """
    n = max(len(recorded), len(recomputed))
    for i in range(n):
        a = recorded[i] if i < len(recorded) else None
        b = recomputed[i] if i < len(recomputed) else None
        if a is None and not finished:
            return None
        m = event_mismatch(i, a, b)
        if m is not None:
            return m
    return None


# ---------------------------------------------------------------------------- files


def _read_timed(path: str | Path) -> tuple[list[Timed], bool]:
    from dalog.mcap_io import open_recording

    rec = open_recording(path)
    timed = [(m.event, m.log_time_ns) for m in rec.messages()]
    return timed, rec.finished


_Q_TOPIC = ev.TOPICS[ev.QSnapshot]


def _read_for_replay(path: Path) -> tuple[list[Timed], dict[str, ev.QSnapshot]]:
    """The recording without its Q snapshots, and the last snapshot of each block.

    A replay re-derives every snapshot, so decoding the recorded ones (the bulk of a
    file) would only serve the summary's "old" final probabilities: those come from the
    last snapshot of each block, decoded from the end. Blocks keep the learner's order.
    """
    from dalog.mcap_io import Message, open_recording

    timed: list[Timed] = []
    raws = []
    for m in open_recording(path).messages_skipping((_Q_TOPIC,)):
        if isinstance(m, Message):
            timed.append((m.event, m.log_time_ns))
        else:
            raws.append(m)
    last: dict[str, ev.QSnapshot] = {}
    start = timed[0][0] if timed else None
    blocks = get_learner(start.learner).blocks if isinstance(start, ev.SessionStart) else ()
    for raw in reversed(raws):
        snap = raw.decode().event
        assert isinstance(snap, ev.QSnapshot)
        last.setdefault(snap.block, snap)
        if blocks and len(last) == len(blocks):
            break
    order = {b: i for i, b in enumerate(blocks)}
    return timed, dict(sorted(last.items(), key=lambda kv: order.get(kv[0], len(order))))


def replay_file(src: str | Path, dst: str | Path, *, overrides: Mapping[str, str] | None = None,
                learner: str | None = None, seed: int | None = None,
                cross_learner: bool = False, overwrite: bool = False) -> ReplaySummary:
    """Replay ``src`` into ``dst`` (bulk mode); nothing is written on any error."""
    from dalog.mcap_io import write_recording

    src_p, dst_p = Path(src), Path(dst)
    if dst_p.resolve() == src_p.resolve() or (dst_p.exists() and dst_p.samefile(src_p)):
        raise OutputExistsError(f"{dst}: is the input itself; choose another output")
    if dst_p.exists() and not overwrite:
        raise OutputExistsError(f"{dst}: already exists (use --force to overwrite)")
    with _gc_paused():  # from reading to writing (see _gc_paused)
        timed, old_last = _read_for_replay(src_p)
        out, summary = replay_stream(timed, source=str(src_p), source_sha256=sha256_of(src_p),
                                     overrides=overrides, learner=learner, seed=seed,
                                     cross_learner=cross_learner, old_last=old_last)
        # Not validated again: every input was validated as it was read, and every derived
        # event is the learner's own output (validated by its property tests and by
        # ``dalog verify``, which reads the file back through the validating reader).
        write_recording(dst_p, out, mode="bulk", overwrite=overwrite, validate=False)
        del timed, out  # freed while paused: the collector never has to look at them
    return summary


class VerifyResult(msgspec.Struct, frozen=True):
    file: str
    ok: bool
    events: int
    finished: bool
    mismatch: Mismatch | None


def verify_file(path: str | Path) -> VerifyResult:
    """Re-reduce ``path`` with its own learner, parameters and seed and compare."""
    from dalog.reduce import derive

    timed, finished = _read_timed(path)
    recorded = [e for e, _ in timed]
    _start_of(recorded, str(path))
    start = recorded[0]
    assert isinstance(start, ev.SessionStart)
    try:
        recomputed = list(derive(recorded, forced="replay" in start.metadata))
    except DalogError as exc:
        raise DalogError(f"{path}: cannot re-reduce: {exc}") from None
    m = first_mismatch(recorded, recomputed, finished=finished)
    return VerifyResult(file=str(path), ok=m is None, events=len(recorded), finished=finished,
                        mismatch=m)


class DiffResult(msgspec.Struct, frozen=True):
    a: str
    b: str
    turns: int
    #: first turn where the two recordings' decisions chose differently (closed loop)
    first_choice_difference: int | None
    #: first turn where a learner's own draw would have chosen otherwise than recorded
    first_divergence_a: int | None
    first_divergence_b: int | None
    divergences_a: int
    divergences_b: int
    splits_a: tuple[tuple[int, str, str], ...]
    splits_b: tuple[tuple[int, str, str], ...]
    final: tuple[tuple[str, str, str, float | None, float | None], ...]


def _inputs(events: Iterable[ev.Event]) -> list[ev.Event]:
    return [ev.without_seq(e) for e in events if ev.is_input(e)
            and not isinstance(e, ev.SessionStart)]


def _divergent_turns(events: Sequence[ev.Event]) -> list[int]:
    start = events[0]
    assert isinstance(start, ev.SessionStart)
    learner = get_learner(start.learner)
    params = params_of(learner.params_type, dict(start.params))
    return [d.turn for d in events if isinstance(d, ev.Decision)
            and learner.divergences(d, params)]


def diff_streams(a: Sequence[ev.Event], b: Sequence[ev.Event], *, name_a: str = "A",
                 name_b: str = "B") -> DiffResult:
    """Compare two recordings of the same inputs (e.g. a file and its replay)."""
    _start_of(a, name_a)
    _start_of(b, name_b)
    ia, ib = _inputs(a), _inputs(b)
    for x, y in zip(ia, ib, strict=False):
        if x != y:
            raise DalogError(f"{name_a} and {name_b} do not hold the same inputs: they differ "
                             f"at turn {x.turn} ({ev.kind_of(type(x))} vs "
                             f"{ev.kind_of(type(y))})")
    if len(ia) != len(ib):
        raise DalogError(f"{name_a} and {name_b} do not hold the same inputs: {len(ia)} vs "
                         f"{len(ib)} input events")
    da = [d for d in a if isinstance(d, ev.Decision)]
    db = [d for d in b if isinstance(d, ev.Decision)]
    first_choice = next((x.turn for x, y in zip(da, db, strict=False)
                         if {k: c.action for k, c in x.blocks.items()}
                         != {k: c.action for k, c in y.blocks.items()}
                         or (x.motion, x.speech) != (y.motion, y.speech)), None)
    va, vb = _divergent_turns(a), _divergent_turns(b)
    return DiffResult(
        a=name_a, b=name_b, turns=sum(isinstance(e, ev.Reward) for e in a),
        first_choice_difference=first_choice,
        first_divergence_a=va[0] if va else None, first_divergence_b=vb[0] if vb else None,
        divergences_a=len(va), divergences_b=len(vb),
        splits_a=_splits(a), splits_b=_splits(b), final=compare_final(a, b))


def diff_files(a: str | Path, b: str | Path) -> DiffResult:
    ta, _ = _read_timed(a)
    tb, _ = _read_timed(b)
    return diff_streams([e for e, _ in ta], [e for e, _ in tb], name_a=str(a), name_b=str(b))
