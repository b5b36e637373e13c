"""Benchmark of dalog table over many files (--jobs 1 vs 2) and over a 10,000-session dataset.

Simulates ``--files`` recordings (default 1,000) of ``--turns`` turns (default 200) with
:func:`dalog.replication.simulate.simulate` (the five built-in personas in turn, both learners in
turn), then, in the same run:

* **files**: ``dalog table utterances|outcomes FILES -f csv`` with ``--jobs 1`` and
  ``--jobs 2``, interleaved, best of ``--repeat``; the outputs must be byte-identical;
  target: ``--jobs 2`` at least 1.7x faster;
* **dataset**: ``dalog export FILES --dataset`` (``--jobs 2``), then a dataset of
  ``--sessions`` sessions (default 10,000: the exported parts copied under new file
  names, ``--sessions / --files`` times; the query sees 10,000 distinct sessions), and
  every ``dalog table WHAT --from DATASET`` on it (``curves`` written to parquet): wall
  time and peak RSS of the process (``os.wait4``); target: under 1 GB.

Run: ``.venv/bin/python benchmarks/bench_dataset.py [--files N] [--sessions M] [--turns T]
[--repeat R] [--cache DIR] [--quick]``. ``--cache`` keeps the recordings and datasets.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import polars as pl

PERSONAS = ("yes-only", "no-from-start", "staged", "tightening", "patient")
LEARNERS = ("stepwise", "switching")
DALOG = [sys.executable, "-m", "dalog"]


def _simulate(args: tuple[Path, int, int]) -> None:
    from dalog.mcap import write_recording
    from dalog.replication.simulate import simulate

    folder, i, turns = args
    persona, learner = PERSONAS[i % len(PERSONAS)], LEARNERS[(i // len(PERSONAS)) % 2]
    path = folder / f"s{i:05d}.mcap"
    if not path.exists():
        write_recording(path, simulate(persona, learner, seed=i, turns=turns,
                                       participant=f"sim{i:05d}"), mode="bulk")


def make_files(folder: Path, n: int, turns: int) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(max_workers=os.cpu_count()) as pool:
        list(pool.map(_simulate, [(folder, i, turns) for i in range(n)], chunksize=16))
    return [folder / f"s{i:05d}.mcap" for i in range(n)]


def run(args: list[str], out: Path | None = None) -> tuple[float, int]:
    """Wall seconds and peak RSS (bytes) of one dalog command (stdout to ``out``)."""
    env = {**os.environ, "CI": "1"}
    t0 = time.perf_counter()
    with open(out or os.devnull, "wb") as f:
        proc = subprocess.Popen([*DALOG, *args], stdout=f, stderr=subprocess.PIPE, env=env)
        _, status, usage = os.wait4(proc.pid, 0)
    took = time.perf_counter() - t0
    err = proc.stderr.read().decode() if proc.stderr else ""
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"dalog {' '.join(args[:3])} ... failed: {err}")
    return took, usage.ru_maxrss * 1024


def grow(src: Path, dst: Path, copies: int) -> None:
    """A dataset of ``copies`` x the sessions of ``src``: its part renamed per copy."""
    if dst.exists():
        return
    tmp = dst.with_name(dst.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(src, tmp)
    (part,) = sorted((tmp / "parts").iterdir())
    for c in range(1, copies):
        for f in sorted(part.glob("*/*.parquet")):
            target = tmp / "parts" / f"{c + 1:06d}" / f.parent.name / f.name
            target.parent.mkdir(parents=True, exist_ok=True)
            df = pl.read_parquet(f)
            df.with_columns(pl.col("file").str.replace(r"^s", f"c{c}-"),
                            pl.col("participant") + f"-c{c}").write_parquet(target)
    tmp.rename(dst)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", type=int, default=1000)
    ap.add_argument("--sessions", type=int, default=10_000)
    ap.add_argument("--turns", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--cache", type=Path, default=None)
    ap.add_argument("--quick", action="store_true", help="100 files, 1,000 sessions, 1 run")
    args = ap.parse_args()
    if args.quick:
        args.files, args.sessions, args.repeat = 100, 1000, 1
    tmp = tempfile.TemporaryDirectory() if args.cache is None else None
    root = Path(tmp.name) if tmp is not None else args.cache
    t0 = time.perf_counter()
    files = make_files(root / f"files-{args.files}x{args.turns}", args.files, args.turns)
    gen_s = time.perf_counter() - t0
    mb = sum(f.stat().st_size for f in files) / 1e6
    print(f"{args.files:,} recordings x {args.turns} turns ({mb:.0f} MB; simulated in "
          f"{gen_s:.0f} s), {os.cpu_count()} cores, polars {pl.__version__}; best of "
          f"{args.repeat}\n")

    print("| table over files | --jobs 1 (s) | --jobs 2 (s) | speed-up | peak RSS --jobs 2 "
          "| identical |")
    print("|---|---:|---:|---:|---:|---|")
    names = [str(f) for f in files]
    speedups = []
    for what in ("utterances", "outcomes"):
        times: dict[int, list[float]] = {1: [], 2: []}
        rss = 0
        for _ in range(args.repeat):
            for jobs in (1, 2):
                s, r = run(["table", what, *names, "-f", "csv", "--jobs", str(jobs)],
                           root / f"{what}-{jobs}.csv")
                times[jobs].append(s)
                rss = max(rss, r) if jobs == 2 else rss
        same = ((root / f"{what}-1.csv").read_bytes() == (root / f"{what}-2.csv").read_bytes())
        one, two = min(times[1]), min(times[2])
        speedups.append(one / two)
        print(f"| {what} | {one:.2f} | {two:.2f} | {one / two:.2f}x | {rss / 2**20:.0f} MiB "
              f"| {'yes' if same else 'NO'} |")
    print(f"\ntarget --jobs 2 >= 1.7x --jobs 1: "
          f"{'met' if min(speedups) >= 1.7 else 'NOT met'}\n")

    small = root / f"dataset-{args.files}x{args.turns}"
    if not small.exists():
        s, r = run(["export", *names, "--dataset", str(small), "--jobs", "2"])
        print(f"`dalog export --dataset` of the {args.files:,} files (--jobs 2): {s:.1f} s, "
              f"peak RSS {r / 2**20:.0f} MiB\n")
    big = root / f"dataset-{args.sessions}x{args.turns}"
    grow(small, big, max(1, args.sessions // args.files))
    size = sum(f.stat().st_size for f in big.rglob("*.parquet")) / 1e6
    print(f"| table --from a dataset of {args.sessions:,} sessions ({size:.0f} MB parquet) "
          f"| seconds | peak RSS |")
    print("|---|---:|---:|")
    worst = 0
    for what in ("utterances", "outcomes", "tightening", "stages", "curves"):
        out = ["-f", "parquet", "-o", str(root / "curves.parquet"), "--force"] \
            if what == "curves" else ["-f", "csv"]
        s, r = run(["table", what, "--from", str(big), *out])
        worst = max(worst, r)
        print(f"| {what} | {s:.1f} | {r / 2**20:.0f} MiB |")
    print(f"\ntarget peak RSS < 1 GB: {'met' if worst < 1e9 else 'NOT met'}")
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
