"""Sweep kernel: compiled batch kernel against the previous numpy kernel, and sweep memory.

Run: ``.venv/bin/python benchmarks/bench_sweep.py [--quick]``. Prints a markdown table.

Throughput: one simulated recording per learner (``--turns`` 200; persona ``patient`` for
stepwise, ``staged`` for switching: splits, a policy change, corrections), P random
parameter sets (alpha, tau, and split_threshold or recall_threshold); the kernel
(``dalog.learners.batch.run(..., decisions=False)``) against the previous kernel kept in
``benchmarks/baseline_batch.py`` (copied, not imported), interleaved, best of
``--repeat``. Rate = rewarded turns x parameter sets per second. Target at P = 10,000:
>= 3x the baseline.

Memory: peak RSS (the child's own VmHWM) of one ``sweep_files`` call (tidy rows, ``--jobs 1``) in a
fresh process, for a 100-turn recording at P = 10^4, 10^5, 10^6, and for a 100,000-turn
recording at P = 16,384 (target: under 1 GB; flat in P).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from baseline_batch import run_baseline

from dalog.learners.batch import ParamSets, compile_recording, run
from dalog.replication.simulate import events_of, simulate

PERSONAS = {"stepwise": "patient", "switching": "staged"}
TARGET_RATIO = 3.0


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


def throughput(turns: int, sizes: tuple[int, ...], repeat: int) -> list[str]:
    rows = []
    for learner, persona in PERSONAS.items():
        prog = compile_recording(events_of(simulate(persona, learner, seed=1, turns=turns)))
        for size in sizes:
            ps = param_sets(learner, dict(prog.params), size)
            run(prog, ps.slice(0, 2), decisions=False)  # load the compiled loops
            new = old = float("inf")
            for _ in range(repeat):
                t0 = time.perf_counter()
                res = run(prog, ps, decisions=False)
                new = min(new, time.perf_counter() - t0)
                t0 = time.perf_counter()
                base = run_baseline(prog, ps)
                old = min(old, time.perf_counter() - t0)
            gap = max(float(np.nanmax(np.abs(np.where(
                res.visible[b][..., None], res.p[b] - base["p"][b], 0.0)))) for b in res.p)
            steps = prog.rewards * size
            ratio = old / new
            mark = ""
            if size == 10_000:
                mark = "met" if ratio >= TARGET_RATIO else "**missed**"
            rows.append(f"| {learner} | {size:,} | {steps / old / 1e6:,.1f} | "
                        f"{steps / new / 1e6:,.1f} | {new / steps * 1e9:.1f} | "
                        f"{ratio:.2f}x | {gap:.0e} | {mark} |")
    return rows


_CHILD = """
import json, sys, time
from dalog.replay.sweep import sweep_files
path, grid, out = sys.argv[1], sys.argv[2:-1], sys.argv[-1]
t0 = time.perf_counter()
s = sweep_files([path], grid, out, progress=False, jobs=1, overwrite=True)
# VmHWM: the high-water mark of this process's own address space (ru_maxrss would
# inherit the parent's: Linux carries it over exec, and the parent made the recording)
hwm = next(int(line.split()[1]) for line in open("/proc/self/status")
           if line.startswith("VmHWM:"))
print(json.dumps({"rss": hwm * 1024,
                  "rows": s.rows, "seconds": time.perf_counter() - t0}))
"""


def sweep_memory(path: Path, sets: int, out: Path) -> dict[str, float]:
    a = max(1, round(sets ** 0.5))
    b = -(-sets // a)
    grid = [f"alpha=0.05:0.3:{a}", f"tau=0.08:0.32:{b}"]
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(path), *grid, str(out)],
                          capture_output=True, text=True, check=True)
    got: dict[str, float] = json.loads(proc.stdout.strip().splitlines()[-1])
    got["sets"] = a * b
    return got


def memory(quick: bool) -> list[str]:
    from dalog.mcap import write_recording

    rows = []
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        cases = [(100, s) for s in ((1_000, 10_000) if quick else (10_000, 100_000, 1_000_000))]
        cases.append((2_000 if quick else 100_000, 1_024 if quick else 16_384))
        for turns, sets in cases:
            path = tmp / f"s{turns}.mcap"
            if not path.exists():
                write_recording(path, simulate("patient", "stepwise", seed=2, turns=turns))
            got = sweep_memory(path, sets, tmp / "out.parquet")
            ok = "" if turns < 100_000 else ("met" if got["rss"] < 2**30 else "**missed**")
            rows.append(f"| {turns:,} | {int(got['sets']):,} | {int(got['rows']):,} | "
                        f"{got['rss'] / 2**20:,.0f} | {got['seconds']:.1f} | {ok} |")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes, for a smoke run")
    ap.add_argument("--turns", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=None)
    args = ap.parse_args()
    turns = args.turns or (100 if args.quick else 200)
    repeat = args.repeat or (2 if args.quick else 3)
    sizes = (100, 1_000) if args.quick else (1_000, 10_000)
    lines = [
        "## Sweep kernel: compiled batch kernel vs the previous numpy kernel",
        "",
        f"One simulated {turns}-turn recording per learner, P random parameter sets; "
        f"best of {repeat}, interleaved; M steps/s = million rewarded turns x parameter "
        f"sets per second; max |dp|: largest difference of a final probability. Target at "
        f"P = 10,000: >= {TARGET_RATIO:.0f}x the previous kernel.",
        "",
        "| learner | P | previous M steps/s | new M steps/s | new ns/step | ratio | "
        "max abs dp | target |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
        *throughput(turns, sizes, repeat),
        "",
        "Peak RSS of one `sweep_files` call (tidy rows, jobs 1) in a fresh process; target "
        "for the 100,000-turn recording at P = 16,384: under 1 GB; flat in P.",
        "",
        "| turns | P | rows written | peak RSS (MB) | seconds | target |",
        "|---:|---:|---:|---:|---:|---|",
        *memory(args.quick),
    ]
    print("\n".join(lines))


if __name__ == "__main__":
    main()
