"""Sweep throughput: the vectorized batch reducer against P scalar forced replays.

Run: ``.venv/bin/python benchmarks/bench_sweep.py [--quick]``. Prints a markdown table.

For each learner, one simulated recording of ``--turns`` (200) turns (persona ``patient``
for stepwise, ``staged`` for switching: splits, a policy change, corrections) is swept
in memory with P random parameter sets (alpha, tau, and split_threshold or
recall_threshold) for P = 1, 100, 10,000: compile the recording, run the batch reducer,
build the outcome rows (``dalog.sweep.outcome_frame``), best of ``--repeat`` runs by wall
clock. Throughput is (rewarded turns x parameter sets) / s. The scalar baseline,
measured in the same run, is ``dalog.reduce.derive_with_report(..., forced=True)`` on
``--scalar-sets`` parameter sets, extrapolated per parameter set (its cost is linear in
P), so the ratio is batch / (P scalar replays). Targets at the largest P: >= 5,000,000
turn-parameter steps/s and >= 100x the scalar reducer.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from dalog.events import Event
from dalog.learners.batch import ParamSets, compile_recording, run
from dalog.reduce import derive_with_report
from dalog.simulate import events_of, simulate
from dalog.sweep import outcome_frame

TARGET_RATE = 5_000_000
TARGET_RATIO = 100.0
PERSONAS = {"stepwise": "patient", "switching": "staged"}


def param_sets(learner: str, base: dict[str, Any], size: int, seed: int = 0) -> ParamSets:
    rng = np.random.default_rng(seed)
    vals: dict[str, Any] = {k: np.array([v] * size) for k, v in base.items()}
    vals["alpha"] = rng.uniform(0.05, 0.3, size)
    vals["tau"] = rng.uniform(0.08, 0.32, size)
    if learner == "stepwise":
        vals["split_threshold"] = rng.uniform(0.6, 0.9, size)
    else:
        vals["recall_threshold"] = rng.uniform(0.3, 0.5, size)
    return ParamSets(learner, vals)


def sweep_seconds(events: list[Event], learner: str, size: int, repeat: int) -> float:
    best = float("inf")
    base = compile_recording(events).params
    ps = param_sets(learner, dict(base), size)
    for _ in range(repeat):
        t0 = time.perf_counter()
        prog = compile_recording(events)
        res = run(prog, ps)
        outcome_frame("bench.mcap", prog, ps, res)
        best = min(best, time.perf_counter() - t0)
    return best


def scalar_seconds_per_set(events: list[Event], learner: str, sets: int, repeat: int
                           ) -> float:
    base = compile_recording(events).params
    ps = param_sets(learner, dict(base), sets, seed=1)
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for j in range(sets):
            derive_with_report(events, params=ps.row(j), forced=True)
        best = min(best, time.perf_counter() - t0)
    return best / sets


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes, for a smoke run")
    ap.add_argument("--turns", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=None)
    ap.add_argument("--scalar-sets", type=int, default=None)
    args = ap.parse_args()
    turns = args.turns or (100 if args.quick else 200)
    repeat = args.repeat or (2 if args.quick else 3)
    scalar_sets = args.scalar_sets or (3 if args.quick else 20)
    sizes = (1, 100, 1_000) if args.quick else (1, 100, 10_000)
    lines = [
        "## Sweep: vectorized batch reducer vs scalar forced replay",
        "",
        f"One simulated {turns}-turn recording per learner, P random parameter sets; "
        "sweep = compile + batch reduce + outcome rows, best of "
        f"{repeat}; scalar = `derive_with_report(forced=True)` on {scalar_sets} sets, "
        "extrapolated per set. Steps = rewarded turns x parameter sets. Targets at the "
        f"largest P: >= {TARGET_RATE:,} steps/s and >= {TARGET_RATIO:.0f}x scalar.",
        "",
        "| learner | P | sweep (ms) | steps/s | scalar steps/s | ratio vs P scalar replays "
        "| target |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for learner, persona in PERSONAS.items():
        events = events_of(simulate(persona, learner, seed=1, turns=turns))
        steps = compile_recording(events).rewards
        scalar = steps / scalar_seconds_per_set(events, learner, scalar_sets, repeat)
        for size in sizes:
            rep = repeat if size > 1 else repeat * 5
            sec = sweep_seconds(events, learner, size, rep)
            rate = steps * size / sec
            ratio = rate / scalar
            target = ""
            if size == sizes[-1]:
                ok = rate >= TARGET_RATE and ratio >= TARGET_RATIO
                target = ("not judged (--quick: smaller P)" if args.quick
                          else "met" if ok else "**missed**")
            lines.append(f"| {learner} | {size:,} | {sec * 1e3:.1f} | {rate:,.0f} | "
                         f"{scalar:,.0f} | {ratio:,.1f}x | {target} |")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
