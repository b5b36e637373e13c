"""Scalar reducer throughput of the learners, and the cost of one decision.

Run: ``.venv/bin/python benchmarks/bench_learners.py [--turns 10000] [--repeat 5]``.
Prints a markdown table. Throughput: folding a pre-built input stream of ``--turns``
turns (perception, utterance, reward; 1 in 20 turns with an utterance correction;
random rewards, so the stepwise states split early and its tables are at their largest)
through ``step``, best of ``--repeat`` runs, by wall clock and by process CPU time (the
latter is less disturbed by other load on a shared machine).
Decision cost: ``step(state, utterance)`` on a perceived state (one Decision out),
median over ``--decisions`` calls.
The project target is >= 20,000 turns/s per learner.
"""

from __future__ import annotations

import argparse
import platform
import random
import statistics
import sys
import time
from typing import Any

from dalog.events import Correction, Event, Perception, Reward, Utterance
from dalog.learners import get, make_start, names
from dalog.world import default_world, label

TARGET = 20_000


def input_stream(turns: int, seed: int = 0) -> list[Event]:
    world = default_world()
    rng = random.Random(seed)
    out: list[Event] = []
    seq = 1
    for t in range(1, turns + 1):
        obj = rng.choice(world.objects)
        word = rng.choice(world.words)
        particle = rng.choice(world.particles)
        lab = label(world, obj, word)
        out.append(Perception(seq=seq, turn=t, object=obj, source="simulated"))
        out.append(Utterance(seq=seq + 1, turn=t, text=f"{word} da {particle}", word=word,
                             particle=particle, label=lab))
        if t % 20 == 0:
            w2 = rng.choice(world.words)
            out.append(Correction(seq=seq + 2, turn=t, target="utterance", text=w2, word=w2,
                                  particle=particle, label=label(world, obj, w2)))
        out.append(Reward(seq=seq + 3, turn=t, value=rng.choice((1, -1)), judged_turn=t))
        seq += 10  # room for the derived events; seq values do not affect the cost
    return out


def throughput(learner: str, stream: list[Event], turns: int, repeat: int
               ) -> tuple[float, float]:
    """(turns/s by wall clock, turns/s by process CPU time), best of ``repeat``."""
    lrn = get(learner)
    start = make_start(learner, None, 1, None, "bench")
    best_wall = best_cpu = float("inf")
    for _ in range(repeat):
        state: Any = lrn.init(start)
        step = lrn.step
        t0, c0 = time.perf_counter(), time.process_time()
        for ev in stream:
            state, _ = step(state, ev)
        best_wall = min(best_wall, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return turns / best_wall, turns / best_cpu


def decision_cost_us(learner: str, n: int) -> float:
    lrn = get(learner)
    state: Any = lrn.init(make_start(learner, None, 1, None, "bench"))
    state, _ = lrn.step(state, Perception(seq=1, turn=1, object="apple", source="simulated"))
    u = Utterance(seq=2, turn=1, text="ringo da ka", word="apple", particle="ka", label="yes")
    step = lrn.step
    samples = []
    for _ in range(n):
        t0 = time.perf_counter_ns()
        step(state, u)
        samples.append(time.perf_counter_ns() - t0)
    return statistics.median(samples) / 1000.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--turns", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--decisions", type=int, default=20_000)
    args = ap.parse_args(argv)
    stream = input_stream(args.turns)
    print(f"Python {platform.python_version()} on {platform.machine()}, "
          f"{args.turns} turns (best of {args.repeat}), "
          f"decision cost median of {args.decisions}\n")
    print("| learner | turns/s (wall) | turns/s (CPU) | µs/turn (wall) "
          "| decision µs (median) | target 20k turns/s |")
    print("|---|---:|---:|---:|---:|---|")
    ok = True
    for name in names():
        tps, cpu = throughput(name, stream, args.turns, args.repeat)
        dec = decision_cost_us(name, args.decisions)
        ok &= tps >= TARGET
        print(f"| {name} | {tps:,.0f} | {cpu:,.0f} | {1e6 / tps:.1f} | {dec:.1f} | "
              f"{'met' if tps >= TARGET else 'MISSED'} |")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
