"""Re-reduction of recordings: replay with other parameters, verify, diff.

:class:`Replay` and :func:`verify_events` are streams (a replay writes as it derives,
verify compares side by side with its re-reduction: memory does not grow with the
session); :func:`replay_stream` and :func:`verify_stream` are the same on lists; the
``*_file`` functions read and write MCAP through :mod:`dalog.mcap`. Comparisons of whole
recordings (first mismatch, diff) are in :mod:`dalog.reduce.compare`.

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
  must be a prefix of the re-reduction (its last turn may be cut). A recording whose
  session was never closed (no SessionEnd: a killed session, also after ``dalog recover``
  gave it a footer) is unfinished in this sense, and the result says where it was cut.
* Undo: an undone reward stays in the file with its derived events, and so does the Undo
  with its own (the restored tables); re-reduction derives both again. Turn counts count
  only rewards that were not undone.
* A live recording cut between an utterance and its decision (SIGKILL) is replayed
  without that last, unanswered input, and the summary says so.
"""

from __future__ import annotations

import collections
import contextlib
import gc
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import msgspec

import dalog
from dalog import events as ev
from dalog.errors import DalogError, ParameterError
from dalog.events.side import SIDE_TOPICS
from dalog.learners import get as get_learner
from dalog.learners.params import params_of
from dalog.reduce.compare import (
    DiffResult,
    DivergenceCounts,
    Mismatch,
    VerifyResult,
    compare_final,
    compare_last,
    diff_streams,
    event_mismatch,
    final_probabilities,
    first_mismatch,
    start_of,
    verify_events,
    verify_stream,
)
from dalog.reduce.fold import DivergenceReport, derive_groups
from dalog.run import fsio
from dalog.run.fsio import sha256_of
from dalog.world.protocol import kept_rewards

if TYPE_CHECKING:
    from dalog.mcap import RawMessage

__all__ = ["DiffResult", "Mismatch", "Replay", "ReplaySummary", "VerifyResult",
           "compare_final", "diff_files", "diff_streams", "event_mismatch",
           "final_probabilities", "first_mismatch", "replay_file", "replay_stream",
           "sha256_of", "summarize_replay", "verify_events", "verify_file", "verify_stream"]

Timed = tuple[ev.Event, int]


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
    #: the source's last input, left out because the recording ends before its decision
    #: (e.g. "utterance at turn 5 (seq 40)"; empty: nothing left out)
    open_input: str = ""


# ---------------------------------------------------------------------------- pure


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
    replay = Replay(timed, source=source, source_sha256=source_sha256,
                    overrides=overrides, learner=learner, seed=seed,
                    cross_learner=cross_learner)
    with _gc_paused():
        out = list(replay)
    return out, replay.summary(old_last)


class Replay:
    """A replay as a stream: iterate it once for the replayed ``(event, log time)`` pairs,
    in order, as they are derived (nothing of the session is held), then ask for its
    :meth:`summary`. Inputs keep their log times; derived events take their input's."""

    def __init__(self, timed: Iterable[Timed], *, source: str, source_sha256: str,
                 overrides: Mapping[str, str] | None = None, learner: str | None = None,
                 seed: int | None = None, cross_learner: bool = False) -> None:
        self._timed = timed
        self._source, self._sha = source, source_sha256
        self._overrides, self._learner, self._seed = overrides, learner, seed
        self._cross = cross_learner
        self._done: tuple[Any, ...] | None = None

    def _check(self, old_start: ev.SessionStart) -> None:
        learner, source = self._learner, self._source
        if learner is not None and learner != old_start.learner and not self._cross:
            raise ParameterError(
                f"{source} was recorded with learner '{old_start.learner}'; replaying it "
                f"with '{learner}' keeps only the observable response: add --cross-learner "
                "to confirm")
        new_learner = learner or old_start.learner
        if self._overrides:
            base = dict(old_start.params) if new_learner == old_start.learner else {}
            validate_overrides(new_learner,
                               {**{k: str(v) for k, v in base.items()}, **self._overrides})
        if self._seed is None and old_start.seed > ev.MAX_SAFE_INT:
            raise ParameterError(
                f"{source}: its seed {old_start.seed} (a schema v1 recording) is above "
                "2**53 - 1, which a v2 recording cannot hold (JSON readers such as Foxglove "
                "round it); give --seed to replay it with another seed ('dalog verify' "
                "still checks it)")

    def __iter__(self) -> Iterator[Timed]:
        it = iter(self._timed)
        first = next(it, None)
        old_start = start_of([first[0]] if first is not None else [], self._source)
        self._check(old_start)
        times: dict[int, int] = {}  # log times of the inputs read but not yet replayed
        old_splits: list[tuple[int, str, str]] = []
        old_last: dict[str, ev.QSnapshot] = {}
        is_input = ev.is_input

        def recorded() -> Iterator[ev.Event]:
            assert first is not None
            times[0] = first[1]
            yield first[0]
            for i, (e, t) in enumerate(it, 1):
                if is_input(e):
                    times[i] = t
                elif isinstance(e, ev.QSnapshot):
                    old_last[e.block] = e
                elif isinstance(e, ev.StateSplit):
                    old_splits.append((e.turn, e.block, e.parent))
                yield e

        # Teacher-forced in both cases: the new learner takes from each recorded decision
        # what it has (another learner's hidden choices are absent, so it draws its own).
        groups, tally = derive_groups(
            recorded(), learner=self._learner, params=dict(self._overrides or {}) or None,
            seed=self._seed, forced=True)
        # The summary needs only how many, the first and how many per block: counted as
        # they come instead of kept (a million-turn replay diverges ~200,000 times).
        counts = tally.divergences = DivergenceCounts()  # type: ignore[assignment]
        rewards = 0
        splits_new: list[tuple[int, str, str]] = []
        last_new: dict[str, ev.QSnapshot] = {}
        new_start: ev.SessionStart | None = None
        changed: dict[str, dict[str, Any]] = {}
        for e, derived, pos in groups:
            t = times.pop(pos)
            if new_start is None:
                assert isinstance(e, ev.SessionStart)
                changed = changed_parameters(old_start, e)
                new_start = e = self._provenance(old_start, e, changed)
            yield e, t
            if isinstance(e, ev.Reward):
                rewards += 1
            elif isinstance(e, ev.Undo):
                rewards -= 1
            for d in derived:
                yield d, t
                if isinstance(d, ev.QSnapshot):
                    last_new[d.block] = d
                elif isinstance(d, ev.StateSplit):
                    splits_new.append((d.turn, d.block, d.parent))
        assert new_start is not None
        self._done = (new_start.learner, rewards, changed, counts,
                      (tuple(old_splits), old_last), (tuple(splits_new), last_new),
                      tally.open_input)

    def _provenance(self, old_start: ev.SessionStart, new_start: ev.SessionStart,
                    changed: dict[str, dict[str, Any]]) -> ev.SessionStart:
        same_learner = new_start.learner == old_start.learner
        provenance: dict[str, Any] = {
            "source": Path(self._source).name, "source_sha256": self._sha,
            "changed": changed, "dalog_version": dalog.__version__,
            "kept": "every recorded choice" if same_learner else "the observable response",
        }
        if "replay" in old_start.metadata:
            provenance["previous"] = old_start.metadata["replay"]
        return msgspec.structs.replace(
            new_start, metadata={**old_start.metadata, "replay": provenance},
            schema_version=ev.SCHEMA_VERSION)

    def summary(self, old_last: dict[str, ev.QSnapshot] | None = None) -> ReplaySummary:
        """What the replay changed (once iterated); ``old_last``: the source's last
        snapshots, when its stream came without them."""
        assert self._done is not None, "iterate the replay first"
        learner, rewards, changed, report, old, new, open_input = self._done
        if old_last is not None:
            old = (old[0], old_last)
        summary = _summary(self._source, learner, rewards, changed, report, old, new)
        if open_input is not None:
            summary = msgspec.structs.replace(summary, open_input=_described(open_input))
        return summary


def _described(e: ev.Event) -> str:
    return f"{ev.kind_of(type(e))} at turn {e.turn} (seq {e.seq})"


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


def summarize_replay(source: str, old: Sequence[ev.Event], new: Sequence[ev.Event],
                     changed: dict[str, dict[str, Any]],
                     report: DivergenceReport) -> ReplaySummary:
    start = new[0]
    assert isinstance(start, ev.SessionStart)
    return _summary(source, start.learner, sum(1 for _ in kept_rewards(new)),
                    changed, report, _splits_and_last(old), _splits_and_last(new))


_SplitsAndLast = tuple[tuple[tuple[int, str, str], ...], dict[str, ev.QSnapshot]]


class _Divergences(Protocol):
    @property
    def count(self) -> int: ...
    @property
    def first_turn(self) -> int | None: ...
    def by_block(self) -> dict[str, int]: ...


def _summary(source: str, learner: str, turns: int, changed: dict[str, dict[str, Any]],
             report: _Divergences, old: _SplitsAndLast, new: _SplitsAndLast
             ) -> ReplaySummary:
    return ReplaySummary(
        source=source, learner=learner, turns=turns, changed=changed,
        divergences=report.count, first_divergence=report.first_turn,
        divergent_blocks=report.by_block(), splits_old=old[0], splits_new=new[0],
        final=compare_last(old[1], new[1]))


# ---------------------------------------------------------------------------- files


_Q_TOPIC = ev.TOPICS[ev.QSnapshot]
_SKIPPED = frozenset({_Q_TOPIC, *SIDE_TOPICS})


class _Source:
    """A recording read as a stream of ``(event, log time)`` without decoding its Q
    snapshots (the bulk of a file, which a replay re-derives): only the last snapshot of
    each block is decoded at the end, for the summary's old final probabilities."""

    def __init__(self, path: Path) -> None:
        from dalog.mcap import open_recording

        self._recording = open_recording(path)
        self._raw: collections.deque[RawMessage] = collections.deque(maxlen=64)
        self._blocks: tuple[str, ...] = ()
        #: side-stream messages seen (copied through by a second pass when there are any)
        self.side = 0

    def __iter__(self) -> Iterator[Timed]:
        from dalog.mcap import Message

        first = True
        for m in self._recording.messages_skipping(_SKIPPED):
            if isinstance(m, Message):
                if first and isinstance(m.event, ev.SessionStart):
                    with contextlib.suppress(DalogError):
                        self._blocks = get_learner(m.event.learner).blocks
                    # a reward gives one snapshot per block: the last len(blocks) suffice
                    self._raw = collections.deque(maxlen=max(len(self._blocks), 1))
                first = False
                yield m.event, m.log_time_ns
            elif m.is_side:
                self.side += 1
            else:
                self._raw.append(m)

    def last_snapshots(self) -> dict[str, ev.QSnapshot]:
        last: dict[str, ev.QSnapshot] = {}
        for raw in reversed(self._raw):
            snap = raw.decode().event
            assert isinstance(snap, ev.QSnapshot)
            last.setdefault(snap.block, snap)
        order = {b: i for i, b in enumerate(self._blocks)}
        return dict(sorted(last.items(), key=lambda kv: order.get(kv[0], len(order))))


def replay_file(src: str | Path, dst: str | Path, *, overrides: Mapping[str, str] | None = None,
                learner: str | None = None, seed: int | None = None,
                cross_learner: bool = False, overwrite: bool = False) -> ReplaySummary:
    """Replay ``src`` into ``dst``: its inputs through a learner again, a new recording.

    Reads and writes as streams (bounded memory). ``dst`` appears only when complete; on
    any error or interruption nothing is written (an old ``dst`` stays as it was), and
    never over ``src`` (by inode).

    Parameters
    ----------
    src, dst
        The recording to replay and the new one (bulk mode, indexed).
    overrides
        Learner parameters ``NAME -> VALUE`` (as ``--set``); the others keep the recorded
        values.
    learner
        Another learner for the same inputs (with ``cross_learner``); default: the
        recorded one.
    seed
        Another seed for the learner's draws; default: the recorded one.
    cross_learner
        Confirm that ``learner`` differs from the recorded one: only the observable
        response (motion, speech) is kept, the new learner's hidden choices are its own.
    overwrite
        Replace an existing ``dst`` (atomically) instead of refusing it.

    Returns
    -------
    ReplaySummary
        What changed (parameters, learner, seed, with the old values), the divergences
        from the recorded choices, the splits of both and the final probabilities of both;
        the provenance is also in the new file's ``metadata["replay"]``.
    """
    from dalog.mcap import RecordingWriter

    src_p, dst_p = Path(src), Path(dst)
    fsio.check_output(dst_p, overwrite=overwrite, inputs=[src_p])
    source = _Source(src_p)
    replay = Replay(source, source=str(src_p), source_sha256=sha256_of(src_p),
                    overrides=overrides, learner=learner, seed=seed,
                    cross_learner=cross_learner)
    with _gc_paused(), RecordingWriter(dst_p, mode="bulk", overwrite=overwrite,
                                       validate=False, inputs=[src_p]) as writer:
        # Not validated again: every input was validated as it was read, and every derived
        # event is the learner's own output (validated by its property tests and by
        # ``dalog verify``, which reads the file back through the validating reader).
        for e, t in replay:
            writer.write(e, t)
        if source.side:  # the side streams, copied through after the events
            from dalog.mcap import open_recording

            for m in open_recording(src_p).side_messages():
                writer.write_side_raw(m.schema, m.data, m.log_time_ns, m.publish_time_ns)
    return replay.summary(source.last_snapshots())


def verify_file(path: str | Path) -> VerifyResult:
    """Re-reduce ``path`` with its own learner, parameters and seed and compare (read as a
    stream: see :func:`verify_events`)."""
    from dalog.mcap import open_recording

    recording = open_recording(path)
    return verify_events(recording.events(), name=str(path),
                         file_finished=lambda: recording.finished)


def diff_files(a: str | Path, b: str | Path) -> DiffResult:
    """Compare two recordings, each read once as a stream, side by side."""
    from dalog.mcap import read_events

    return diff_streams(read_events(a), read_events(b), name_a=str(a), name_b=str(b))
