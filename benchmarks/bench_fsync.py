"""Live decision latency with fsync: one sync per group instead of one per message.

A live session with ``fsync=True`` (``dalog record --fsync``) must have each answered
turn on disk before it answers. The latency a robot waits for is from its utterance to
the decision being durable: with ``RecordingWriter.write_group`` that is one chunk (the
utterance and its decision) and one ``fdatasync``; written a message at a time (dalog
0.1, and ``write`` per event) it is one sync per message. Both are measured in the same
run, alternating turn by turn, on a file in the repository's folder (a real disk, not a
tmpfs), for a stepwise learner's real events: per turn a perception, then the utterance
and its decision (timed), then the reward and its derived events.

Then the same at the level a robot sees it: two :class:`dalog.Session` with
``fsync=True``, today's (an input and its derived events: one group) and the previous
write path (a message at a time: ``benchmarks/baseline_session.py``), alternating turn by
turn; timed is ``Session.hear`` (parse, learner, write, sync), the decision's latency.

Run: ``.venv/bin/python benchmarks/bench_fsync.py [--turns N] [--quick]``
(``--quick``: 100 turns). Target: decision p99 under 10 ms with fsync.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from baseline_session import PerMessageSession

from dalog import events as ev
from dalog.learners import make_start
from dalog.mcap import RecordingWriter
from dalog.record.session import SessionCore
from dalog.world import default_world

TARGET_MS = 10.0
TEACHER = (("apple", "ringo da yo", 1), ("banana", "banana desu ka", -1),
           ("apple", "ringo desu ne", 1))


def session_groups(turns: int) -> list[list[tuple[ev.Event, int]]]:
    start = make_start("stepwise", None, seed=3, world=default_world(), participant="fsync")
    core = SessionCore(start)
    t = 1_700_000_000 * 10**9
    out = [[(start, t)]]
    for turn in range(turns):
        obj, text, value = TEACHER[turn % len(TEACHER)]
        for events in (core.perceive(obj, "simulated"), core.hear(text),
                       core.reward(value, latency_s=0.4)):
            t += 10**9
            out.append([(e, t) for e in events])
    return out


def session_latency(turns: int, folder: Path) -> dict[str, tuple[list[float], int]]:
    """``Session.hear`` latency (ms) of today's and the previous write path, and the
    number of syncs each made."""
    import itertools

    from dalog import Session

    kinds = {"per group (today)": Session, "per message (baseline)": PerMessageSession}
    clock = itertools.count(1_700_000_000 * 10**9, 10**9)
    sessions = {name: kind(folder / f"s{i}.mcap", participant="fsync", seed=3, fsync=True,
                           clock=lambda: next(clock))
                for i, (name, kind) in enumerate(kinds.items())}
    files = {s._writer._fileno: name for name, s in sessions.items()}
    syncs = dict.fromkeys(kinds, 0)
    real = os.fdatasync

    def counting(fd: int) -> None:
        if fd in files:
            syncs[files[fd]] += 1
        real(fd)

    lat: dict[str, list[float]] = {name: [] for name in kinds}
    os.fdatasync = counting  # type: ignore[assignment]
    try:
        for turn in range(turns):
            obj, text, value = TEACHER[turn % len(TEACHER)]
            for name, s in sessions.items():
                s.perceive(obj)
                t0 = time.perf_counter()
                s.hear(text)
                lat[name].append((time.perf_counter() - t0) * 1e3)
                s.reward(value)
        for s in sessions.values():
            s.close()
    finally:
        os.fdatasync = real  # type: ignore[assignment]
    return {name: (lat[name], syncs[name]) for name in kinds}


def p(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--turns", type=int, default=None, help="default 500")
    parser.add_argument("--quick", action="store_true", help="100 turns")
    args = parser.parse_args()
    turns = args.turns or (100 if args.quick else 500)
    groups = session_groups(turns)
    here = Path(__file__).resolve().parent
    latency: dict[str, list[float]] = {"per group": [], "per message": []}
    syncs: dict[str, int] = {}
    with tempfile.TemporaryDirectory(dir=here) as tmp:
        writers = {name: RecordingWriter(Path(tmp) / f"{i}.mcap", mode="durable", fsync=True)
                   for i, name in enumerate(latency)}
        counted = {name: 0 for name in latency}
        real = os.fdatasync

        def counting(fd: int) -> None:
            for name, w in writers.items():
                if w._fileno == fd:
                    counted[name] += 1
            real(fd)

        os.fdatasync = counting  # type: ignore[assignment]
        try:
            for group in groups:
                timed = any(isinstance(e, ev.Decision) for e, _ in group)
                for name, writer in writers.items():
                    t0 = time.perf_counter()
                    if name == "per group":
                        writer.write_group(group)
                    else:
                        for item in group:
                            writer.write_group([item])
                    if timed:
                        latency[name].append((time.perf_counter() - t0) * 1e3)
            for writer in writers.values():
                writer.close()
        finally:
            os.fdatasync = real  # type: ignore[assignment]
        syncs = counted
        live = session_latency(turns, Path(tmp))
    print(f"{turns} turns of a stepwise learner, fsync=True, {len(groups)} groups; decision "
          "latency = utterance received -> utterance and decision durable (ms)\n")
    print("| written | syncs per turn | median ms | p99 ms | max ms | target p99 |")
    print("|---|---:|---:|---:|---:|---|")
    for name, values in latency.items():
        p99 = p(values, 0.99)
        verdict = "met" if p99 < TARGET_MS else "NOT met"
        print(f"| {name} | {syncs[name] / turns:.1f} | {statistics.median(values):.2f} | "
              f"{p99:.2f} | {max(values):.2f} | < {TARGET_MS:.0f} ms {verdict} |")

    print(f"\n`dalog.Session(fsync=True)`, {turns} turns each, alternating; decision latency "
          "= `Session.hear` (parse, learner, group written and synced), ms\n")
    print("| write path | syncs per turn | median ms | p99 ms | max ms | target p99 |")
    print("|---|---:|---:|---:|---:|---|")
    for name, (values, n) in live.items():
        p99 = p(values, 0.99)
        verdict = "met" if p99 < TARGET_MS else "NOT met"
        print(f"| {name} | {n / turns:.1f} | {statistics.median(values):.2f} | "
              f"{p99:.2f} | {max(values):.2f} | < {TARGET_MS:.0f} ms {verdict} |")


if __name__ == "__main__":
    main()
