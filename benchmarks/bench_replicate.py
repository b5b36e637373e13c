"""Replication of the paper: batch closed loop vs scalar simulate, replicate and fit times.

1. The batch closed loop (:func:`dalog.teachers.batch.simulate_batch`) against the scalar
   :func:`dalog.replication.simulate.simulate`, both in this process, same persona and parameters:
   sessions/s at 10,000 sessions with distinct seeds (the scalar's rate from
   ``--scalar-runs`` sessions, the batch best of 3, caches cleared each time). Target:
   >= 100x.
2. ``dalog replicate --seeds 100`` as a subprocess (start-up included), default jobs.
   Target: under 2 minutes.
3. ``dalog fit`` of Experiment 1 over 1,000 parameter sets (recall_threshold 25 x
   memory_update 2 x q_init 20) x 14 personas x 50 seeds, default jobs. Target: under
   10 minutes.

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

FIT_GRID = ("recall_threshold=0.1:0.7:25", "memory_update=always,memorize_only",
            "q_init=-0.5:0.5:20")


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
    grid = ("recall_threshold=0.1:0.7:5", "q_init=-0.5:0.5:4") if args.quick else FIT_GRID
    fit_seeds = "5" if args.quick else "50"
    fit = cli_seconds("fit", "-e", "1", *(f"--grid={g}" for g in grid), "--seeds", fit_seeds,
                      "--quiet")
    sets = 20 if args.quick else 1000
    print(f"| `dalog fit -e 1` {sets:,} sets x 14 personas x {fit_seeds} seeds "
          f"(`{' '.join('--grid ' + g for g in grid)}`) | {fit:.1f} | < 600 s "
          f"{'met' if fit < 600 else 'MISSED'} |")
    print(f"\n{os.cpu_count()} cores; default `--jobs` (the available cores).")


if __name__ == "__main__":
    main()
