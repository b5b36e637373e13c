"""Live decision latency with fsync: one sync per group instead of one per message.

A live session with ``fsync=True`` (``dalog record --fsync``) must have each answered
turn on disk before it answers. The latency a robot waits for is from its utterance to
the decision being durable: with ``RecordingWriter.write_group`` that is one chunk (the
utterance and its decision) and one ``fdatasync``; written a message at a time (dalog
0.1, and ``write`` per event) it is one sync per message. Both are measured in the same
run, alternating turn by turn, on a file in the repository's folder (a real disk, not a
tmpfs), for a stepwise learner's real events: per turn a perception, then the utterance
and its decision (timed), then the reward and its derived events.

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

from dalog import events as ev
from dalog.learners import make_start
from dalog.mcap import RecordingWriter
from dalog.session import SessionCore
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
    print(f"{turns} turns of a stepwise learner, fsync=True, {len(groups)} groups; decision "
          "latency = utterance received -> utterance and decision durable (ms)\n")
    print("| written | syncs per turn | median ms | p99 ms | max ms | target p99 |")
    print("|---|---:|---:|---:|---:|---|")
    for name, values in latency.items():
        p99 = p(values, 0.99)
        verdict = "met" if p99 < TARGET_MS else "NOT met"
        print(f"| {name} | {syncs[name] / turns:.1f} | {statistics.median(values):.2f} | "
              f"{p99:.2f} | {max(values):.2f} | < {TARGET_MS:.0f} ms {verdict} |")


if __name__ == "__main__":
    main()
