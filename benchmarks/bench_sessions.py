"""Live-session latency over the line protocol, and simulated sessions per second.

1. ``dalog record --jsonl`` in a subprocess, driven like a robot: per turn a perception
   line, an utterance line (timed), a reward line. The latency is measured by the robot's
   side, from writing the utterance line to reading the decision line: it includes both
   pipe hops, the parse, the learner's decision and the durable write with its flush, so
   it bounds the "utterance read -> decision written" latency from above. Target p99 <= 5 ms.
2. ``dalog simulate --runs``: sessions per second (tightening persona, 94 turns, stepwise
   and switching), written as bulk files, against the same sessions simulated without
   writing (the writer's share).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def line_protocol_latency(turns: int) -> tuple[float, float, float]:
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "bench.mcap"
        proc = subprocess.Popen(
            [sys.executable, "-m", "dalog", "record", "--jsonl", "-o", str(f), "-p", "B",
             "--seed", "1"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1,
            env={**os.environ, "CI": "1"})
        assert proc.stdin is not None and proc.stdout is not None
        assert '"ready"' in proc.stdout.readline()  # start-up is not a decision's latency
        objects = ["apple", "banana"]
        texts = ["ringo da yo", "banana desu ka", "oishi sou da ne"]
        lat = []
        for t in range(turns):
            proc.stdin.write(json.dumps({"type": "perception", "object": objects[t % 2]}) + "\n")
            proc.stdin.flush()
            line = json.dumps({"type": "utterance", "text": texts[t % 3]}) + "\n"
            t0 = time.perf_counter()
            proc.stdin.write(line)
            proc.stdin.flush()
            reply = proc.stdout.readline()
            lat.append(time.perf_counter() - t0)
            assert '"decision"' in reply, reply
            proc.stdin.write(json.dumps({"type": "reward", "value": 1 if t % 3 else -1}) + "\n")
            proc.stdin.flush()
        proc.stdin.write('{"type": "end"}\n')
        proc.stdin.close()
        proc.wait(timeout=60)
    lat.sort()
    return (statistics.median(lat) * 1e3, lat[int(0.99 * (len(lat) - 1))] * 1e3,
            lat[-1] * 1e3)


def simulated_rate(runs: int, learner: str) -> tuple[float, float]:
    from dalog.simulate import simulate
    from dalog.simulation_files import simulate_files

    t0 = time.perf_counter()
    for s in range(runs):
        simulate("tightening", learner, seed=s)
    pure = runs / (time.perf_counter() - t0)
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        simulate_files(Path(d) / "runs", persona="tightening", learner=learner, turns=None,
                       seed=0, runs=runs, params=[], persona_overrides=[])
        written = runs / (time.perf_counter() - t0)
    return pure, written


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    turns = 200 if args.quick else 1000
    runs = 10 if args.quick else 100
    med, p99, worst = line_protocol_latency(turns)
    print("## Live sessions and simulation (issue 4)\n")
    print(f"Line protocol, {turns} turns through `dalog record --jsonl` (robot-side round "
          "trip: utterance line written -> decision line read, durable file flushed):\n")
    print("| median ms | p99 ms | max ms | target p99 |")
    print("|---:|---:|---:|---|")
    print(f"| {med:.2f} | {p99:.2f} | {worst:.2f} | <= 5 ms {'met' if p99 <= 5 else 'MISSED'} |")
    print(f"\n`dalog simulate --runs`, tightening persona (94 turns), {runs} sessions:\n")
    print("| learner | sessions/s simulated | sessions/s simulated + written | turns/s written |")
    print("|---|---:|---:|---:|")
    for learner in ("stepwise", "switching"):
        pure, written = simulated_rate(runs, learner)
        print(f"| {learner} | {pure:.1f} | {written:.1f} | {written * 94:,.0f} |")


if __name__ == "__main__":
    main()
