"""Replication of the paper: batch closed loop vs scalar simulate, replicate and fit times.

1. The batch closed loop (:func:`dalog.teachers.batch.simulate_batch`) against the scalar
   :func:`dalog.replication.simulate.simulate`, both in this process, same persona and parameters:
   sessions/s at 10,000 sessions with distinct seeds (the scalar's rate from
   ``--scalar-runs`` sessions, the batch best of 3, caches cleared each time). Target:
   >= 100x.
2. ``dalog replicate --seeds 100`` as a subprocess (start-up included), default jobs.
   Target: under 2 minutes.
3. ``dalog fit`` of both experiments over the declared unknowns (learner parameters and
   teacher behaviours, ``dalog/data/unknowns.json``): 300 optuna candidates per
   experiment x 50 seeds, plus the sensitivity rows, default jobs. Target: under 15
   minutes; also given as a ratio to ``dalog replicate --seeds 50`` in the same run (how
   many replications one fit costs).

Run: ``.venv/bin/python benchmarks/bench_replicate.py [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np
from _timing import best


def batch_vs_scalar(name: str, sessions: int, scalar_runs: int) -> tuple[float, float]:
    from dalog.replication.simulate import simulate
    from dalog.teachers import batch, load_persona

    persona = load_persona(name)
    learner = batch.learner_of(persona)
    t0 = time.perf_counter()
    for s in range(scalar_runs):
        simulate(persona, learner, seed=10**6 + s)
    scalar = scalar_runs / (time.perf_counter() - t0)

    def run() -> None:
        batch._draws.cache_clear()
        batch._schedule.cache_clear()
        batch.simulate_batch(persona, learner, seeds=np.arange(sessions))

    return scalar, sessions / best(run, 3)


def cli_seconds(*args: str) -> float:
    env = {**os.environ, "CI": "1"}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "dalog", *args], capture_output=True,
                          text=True, env=env)
    took = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(proc.stderr)
    return took


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--scalar-runs", type=int, default=200)
    args = ap.parse_args()
    sessions = 1000 if args.quick else 10_000
    scalar_runs = 20 if args.quick else args.scalar_runs
    print("## Replication: batch closed loop, replicate and fit (issue 10)\n")
    print(f"Batch closed loop vs scalar `simulate`, {sessions:,} sessions with distinct "
          f"seeds (scalar rate from {scalar_runs} sessions, batch best of 3):\n")
    print("| persona (learner, turns) | scalar sessions/s | batch sessions/s | batch/scalar "
          "| target |")
    print("|---|---:|---:|---:|---|")
    for name, label in (("S1", "stepwise, 94"), ("P2", "switching, 148")):
        scalar, fast = batch_vs_scalar(name, sessions, scalar_runs)
        ratio = fast / scalar
        print(f"| {name} ({label}) | {scalar:.1f} | {fast:,.0f} | {ratio:.0f}x | >= 100x "
              f"{'met' if ratio >= 100 else 'MISSED'} |")
    seeds = "10" if args.quick else "100"
    rep = cli_seconds("replicate", "--seeds", seeds, "--quiet", "--summary")
    print(f"\n| command | seconds | target |\n|---|---:|---|\n"
          f"| `dalog replicate --seeds {seeds} --summary` | {rep:.1f} | < 120 s "
          f"{'met' if rep < 120 else 'MISSED'} |")
    trials, fit_seeds = ("10", "5") if args.quick else ("300", "50")
    one = cli_seconds("replicate", "--seeds", fit_seeds, "--quiet", "--summary")
    fit = cli_seconds("fit", "--trials", trials, "--seeds", fit_seeds, "--quiet")
    print(f"| `dalog fit --trials {trials} --seeds {fit_seeds}` (both experiments, "
          f"{trials} candidates each, and the sensitivity rows) | {fit:.1f} | < 900 s "
          f"{'met' if fit < 900 else 'MISSED'} |")
    print(f"\nThe fit costs {fit / one:.0f} times `dalog replicate --seeds {fit_seeds}` "
          f"({one:.1f} s) in the same run.")
    print(f"\n{os.cpu_count()} cores; default `--jobs` (the available cores).")


if __name__ == "__main__":
    main()
