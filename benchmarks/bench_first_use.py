"""First use after a fresh set-up: make demo on a new clone, then the first sweep and replicate.

Run: ``.venv/bin/python benchmarks/bench_first_use.py [--quick] [--keep DIR]
[--no-pip-cache]``. Clones this repository's HEAD into a temporary folder with nothing
beside it (no ``../shared``), runs
``make demo`` there (a new virtual environment from requirements.lock, the numba kernels
compiled into their cache, the demo job), then times, in that clone:

* the first ``dalog sweep`` of a 100-turn recording over a 100-point grid (10 x 10), and
  the first ``dalog replicate --seeds 100`` (both experiments);
* the same two commands again (the warm baseline of the same run: what any later use
  costs);
* the same sweep with ``NUMBA_CACHE_DIR`` pointing at an empty folder: what the first
  sweep cost before ``make venv`` compiled the kernels (numba compiles them on first use).

Needs the package registries (the clone installs its lock). Prints a markdown table.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def timed(cmd: list[str], cwd: Path, env: dict[str, str] | None = None) -> float:
    """Wall-clock seconds of ``cmd`` as a whole process (fails loudly if it fails)."""
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    took = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return took


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="replicate with 10 seeds")
    ap.add_argument("--keep", type=Path, help="clone here and keep it (default: a temp dir)")
    ap.add_argument("--no-pip-cache", action="store_true",
                    help="pip downloads every file again (PIP_NO_CACHE_DIR=1), as a new "
                         "machine would")
    args = ap.parse_args()
    seeds = "10" if args.quick else "100"
    base = args.keep or Path(tempfile.mkdtemp(prefix="dalog-first-use-"))
    clone = base / "dalog"
    if clone.exists():
        shutil.rmtree(clone)
    subprocess.run(["git", "clone", "--quiet", str(ROOT), str(clone)], check=True)
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=clone,
                          capture_output=True, text=True, check=True).stdout.strip()
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(CI="1", RERUN_ANALYTICS="0")
    if args.no_pip_cache:
        env["PIP_NO_CACHE_DIR"] = "1"
    demo = timed(["make", "demo"], clone, env)
    dalog = str(clone / ".venv" / "bin" / "dalog")
    rec = clone / "first-use-100.mcap"
    timed([dalog, "simulate", "--teacher", "tightening", "--learner", "stepwise",
           "--turns", "100", "--seed", "7", "-o", str(rec)], clone, env)

    def sweep(out: str, run_env: dict[str, str]) -> float:
        return timed([dalog, "sweep", str(rec), "--grid", "alpha=0.05:0.3:10",
                      "--grid", "tau=0.08:0.32:10", "-o", str(clone / out), "--force"],
                     clone, run_env)

    def replicate() -> float:
        return timed([dalog, "replicate", "--seeds", seeds, "--summary", "-q"], clone, env)

    first_sweep, first_replicate = sweep("s1.parquet", env), replicate()
    again_sweep, again_replicate = sweep("s2.parquet", env), replicate()
    with tempfile.TemporaryDirectory() as empty:
        cold_sweep = sweep("s3.parquet", {**env, "NUMBA_CACHE_DIR": empty})
    print("## First use after a fresh set-up (make demo on a new clone, issue 19)\n")
    cache = "no pip cache (every file downloaded)" if args.no_pip_cache else (
        "pip's download cache as this machine has it")
    print(f"Clone of {head} with nothing beside it; 2 cores; {cache}; replicate --seeds "
          f"{seeds}. Ratios are to the second run of the same command in the same clone.\n")
    print("| step | seconds | / second run |")
    print("|---|---:|---:|")
    print(f"| `make demo` (venv from the lock, kernels compiled, demo job) | {demo:.1f} | |")
    print(f"| first `dalog sweep` (100 turns, 10 x 10 grid) | {first_sweep:.2f} | "
          f"{first_sweep / again_sweep:.2f} |")
    print(f"| second `dalog sweep` | {again_sweep:.2f} | 1.00 |")
    print(f"| `dalog sweep` with an empty numba cache (no warm step) | {cold_sweep:.2f} | "
          f"{cold_sweep / again_sweep:.2f} |")
    print(f"| first `dalog replicate` | {first_replicate:.2f} | "
          f"{first_replicate / again_replicate:.2f} |")
    print(f"| second `dalog replicate` | {again_replicate:.2f} | 1.00 |")
    if args.keep is None:
        shutil.rmtree(base, ignore_errors=True)


if __name__ == "__main__":
    main()
