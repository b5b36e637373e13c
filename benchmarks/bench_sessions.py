"""Live-session latency over the line protocol, and simulated sessions per second.

1. ``dalog record --jsonl`` in a subprocess, driven like a robot: per turn a perception
   line, an utterance line (timed), a reward line. The latency is measured by the robot's
   side, from writing the utterance line to reading the decision line: it includes both
   pipe hops, the parse, the learner's decision and the durable write with its flush (and
   its sync with ``--fsync``), so it bounds the "utterance read -> decision written"
   latency from above. Target p99 <= 5 ms without ``--fsync``, < 10 ms with it. Today's
   write path (one group per input: one chunk, one flush, one sync) runs side by side with
   the previous one (a message at a time, ``benchmarks/baseline_session.py``), two
   sessions alternating turn by turn, files in this folder (a real disk, not a tmpfs);
   the robot pauses 10 ms between the perception and the utterance (:data:`PAUSE_S`).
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

HERE = Path(__file__).resolve().parent
#: The robot's pause between a perception line and the utterance line (a person speaks
#: after the robot has seen the object): dalog has written the reward and the perception
#: by then, so the round trip times the utterance's own group.
PAUSE_S = 0.01
PATHS = {"per group (today)": [sys.executable, "-m", "dalog"],
         "per message (baseline)": [sys.executable, str(HERE / "baseline_session.py")]}


def _robot(command: list[str], f: Path, fsync: bool) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [*command, "record", "--jsonl", "-o", str(f), "-p", "B", "--seed", "1",
         *(["--fsync"] if fsync else [])],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1,
        env={**os.environ, "CI": "1"})
    assert proc.stdout is not None
    assert '"ready"' in proc.stdout.readline()  # start-up is not a decision's latency
    return proc


def line_protocol_latency(turns: int, fsync: bool) -> dict[str, tuple[float, float, float]]:
    """Per write path: (median, p99, max) ms of the utterance -> decision round trip."""
    objects = ["apple", "banana"]
    texts = ["ringo da yo", "banana desu ka", "oishi sou da ne"]
    lat: dict[str, list[float]] = {name: [] for name in PATHS}
    with tempfile.TemporaryDirectory(dir=HERE) as d:
        procs = {name: _robot(cmd, Path(d) / f"{i}.mcap", fsync)
                 for i, (name, cmd) in enumerate(PATHS.items())}
        for t in range(turns):
            for name, proc in procs.items():
                assert proc.stdin is not None and proc.stdout is not None
                proc.stdin.write(json.dumps({"type": "perception",
                                             "object": objects[t % 2]}) + "\n")
                proc.stdin.flush()
                time.sleep(PAUSE_S)  # the person speaks after the robot saw the object
                line = json.dumps({"type": "utterance", "text": texts[t % 3]}) + "\n"
                t0 = time.perf_counter()
                proc.stdin.write(line)
                proc.stdin.flush()
                reply = proc.stdout.readline()
                lat[name].append(time.perf_counter() - t0)
                assert '"decision"' in reply, reply
                proc.stdin.write(json.dumps({"type": "reward",
                                             "value": 1 if t % 3 else -1}) + "\n")
                proc.stdin.flush()
        for proc in procs.values():
            assert proc.stdin is not None
            proc.stdin.write('{"type": "end"}\n')
            proc.stdin.close()
            proc.wait(timeout=60)
    out = {}
    for name, values in lat.items():
        values.sort()
        out[name] = (statistics.median(values) * 1e3, values[int(0.99 * (len(values) - 1))]
                     * 1e3, values[-1] * 1e3)
    return out


def simulated_rate(runs: int, learner: str) -> tuple[float, float]:
    from dalog.replication.simulate import simulate
    from dalog.replication.simulation_files import simulate_files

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
    print("## Live sessions and simulation (issue 4)\n")
    print(f"Line protocol, {turns} turns through `dalog record --jsonl` (robot-side round "
          "trip: utterance line written -> decision line read, durable file flushed; with "
          "`--fsync` synced too; 10 ms between perception and utterance); today's write path "
          "and the previous one side by side, alternating turn by turn:\n")
    print("| write path | --fsync | median ms | p99 ms | max ms | target p99 |")
    print("|---|---|---:|---:|---:|---|")
    for fsync in (False, True):
        target = 10.0 if fsync else 5.0
        for name, (med, p99, worst) in line_protocol_latency(turns, fsync).items():
            verdict = "met" if p99 < target else "MISSED"
            print(f"| {name} | {'yes' if fsync else 'no'} | {med:.2f} | {p99:.2f} | "
                  f"{worst:.2f} | < {target:.0f} ms {verdict} |")
    print(f"\n`dalog simulate --runs`, tightening persona (94 turns), {runs} sessions:\n")
    print("| learner | sessions/s simulated | sessions/s simulated + written | turns/s written |")
    print("|---|---:|---:|---:|")
    for learner in ("stepwise", "switching"):
        pure, written = simulated_rate(runs, learner)
        print(f"| {learner} | {pure:.1f} | {written:.1f} | {written * 94:,.0f} |")


if __name__ == "__main__":
    main()
