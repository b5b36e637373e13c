"""Benchmark of dalog view: one long session (.rrd vs reading it) and many sessions (one .rrd each).

Part 1, one session: a simulated 10,000-turn stepwise session (``dalog.replication.simulate``,
persona ``tightening``, the real learner) is written once with ``dalog.mcap``; then,
in the same run:

* read:  ``list(dalog.mcap.read_messages(path))`` (typed, validated events)
* build: ``dalog.view.save`` of those messages (fold, columns, ``send_columns``, the
  blueprint, the .rrd written and closed)

Target: build <= 3 x read.

Part 2, many sessions: N (default 200) simulated 150-turn sessions (personas in turn,
both learners) are written once; each job then runs in a fresh process that reports its
wall time and peak RSS: the largest sum of the resident sets of the process and all its
descendants (the view's worker processes), sampled every 20 ms, and at least the
process's own ``VmHWM`` (``ru_maxrss`` would also count the parent's memory before
``exec``):

* read one at a time (baseline): every file read into a list of events, then dropped;
* read all: every file's events kept (what a viewer holding every session would need);
* ``dalog view FILES --save DIR/ --jobs 1``: one .rrd per session, one session in memory
  at a time, in one worker process replaced every 24 sessions;
* the same with ``--jobs 2``.

Target: bounded memory: view's peak RSS over N files is within 1.25 x its peak over the
first 24 (``dalog.view.files.RECYCLE``, one worker's lifetime: rerun keeps each recording
stream's memory until its process exits); it does not grow with N as "read all" does.

Run: ``.venv/bin/python benchmarks/bench_view.py [--turns N] [--repeat R] [--sessions S]
[--quick]``. Prints markdown tables (part 1: best of R runs).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("CI", "1")

from _timing import best

from dalog import view
from dalog.mcap import read_messages, write_recording
from dalog.replication.simulate import simulate
from dalog.view.files import RECYCLE

HERE = Path(__file__).resolve()


def one_session(turns: int, repeat: int) -> None:
    stream = simulate("tightening", "stepwise", seed=7, turns=turns)
    with tempfile.TemporaryDirectory() as tmp:
        mcap = Path(tmp) / "session.mcap"
        write_recording(mcap, stream)
        messages = [(m.event, m.log_time_ns) for m in read_messages(mcap)]
        rrd = Path(tmp) / "session.rrd"

        def build() -> None:
            view.save([view.SessionInput(mcap.name, messages)], rrd, overwrite=True)

        read_s = best(lambda: list(read_messages(mcap)), repeat)
        build_s = best(build, repeat)
        mcap_mb = mcap.stat().st_size / 1e6
        rrd_mb = rrd.stat().st_size / 1e6
    ratio = build_s / read_s
    print("## view (dalog view --save)\n")
    print(f"One session: {turns:,} turns, {len(messages):,} events, MCAP {mcap_mb:.1f} MB "
          f"-> .rrd {rrd_mb:.1f} MB; best of {repeat}.\n")
    print("| step | seconds | x read |")
    print("| --- | ---: | ---: |")
    print(f"| read MCAP (dalog.mcap.read_messages) | {read_s:.3f} | 1.00 |")
    print(f"| build .rrd (view.save) | {build_s:.3f} | {ratio:.2f} |")
    print(f"\ntarget: build <= 3 x read: {'met' if ratio <= 3 else 'NOT met'}\n")


def _peak_rss_mb() -> float:
    """This process's own peak resident set (VmHWM), in MB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # pragma: no cover


class _Sampler:
    """The peak, over time, of the resident sets of this process and its descendants."""

    def __init__(self) -> None:
        import threading

        import psutil

        self.me = psutil.Process()
        self.peak = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        import psutil

        while not self._stop.wait(0.02):
            total = 0
            for p in [self.me, *self.me.children(recursive=True)]:
                with contextlib.suppress(psutil.Error):
                    total += p.memory_info().rss
            self.peak = max(self.peak, total)

    def stop(self) -> float:
        self._stop.set()
        self._thread.join()
        return self.peak / 2**20


def _child(job: str, out: str, files: list[str]) -> None:
    """Run one job in this (fresh) process; print its wall time and peak RSS as JSON."""
    sampler = _Sampler()
    t0 = time.perf_counter()
    if job == "read-each":
        for f in files:
            events = list(read_messages(f))
            del events
    elif job == "read-all":
        kept = [list(read_messages(f)) for f in files]
        assert len(kept) == len(files)
    else:
        from dalog.cli import main

        jobs = job.removeprefix("view-")
        try:
            main(["view", *files, "--save", f"{out}/", "--quiet", "--force", "--jobs", jobs])
        except SystemExit as exc:
            if exc.code not in (0, None):
                raise
    wall = time.perf_counter() - t0
    rss_mb = max(_peak_rss_mb(), sampler.stop())
    sys.stderr.flush()
    print(json.dumps({"wall": wall, "rss_mb": rss_mb}))


def _run(job: str, out: Path, files: list[Path]) -> dict[str, float]:
    proc = subprocess.run([sys.executable, str(HERE), "--child", job, str(out),
                           *map(str, files)], capture_output=True, text=True, check=True)
    result: dict[str, float] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def many_sessions(n: int, turns: int) -> None:
    personas = ("tightening", "patient", "staged", "no-from-start", "yes-only")
    with tempfile.TemporaryDirectory() as tmp:
        files = []
        for i in range(n):
            learner = ("stepwise", "switching")[i % 2]
            p = Path(tmp) / f"s{i:04d}.mcap"
            write_recording(p, simulate(personas[i % len(personas)], learner, seed=i + 1,
                                        turns=turns))
            files.append(p)
        mb = sum(f.stat().st_size for f in files) / 1e6
        out = Path(tmp) / "views"
        base = _run("read-each", out, files)
        held = _run("read-all", out, files)
        first = _run("view-1", Path(tmp) / "first", files[:min(n, RECYCLE)])
        built = _run("view-1", out, files)
        rrds = sorted(out.glob("*.rrd"))
        assert len(rrds) == n, (len(rrds), n)
        rrd_mb = sum(r.stat().st_size for r in rrds) / 1e6
        two = _run("view-2", out, files)
    print(f"Many sessions: {n:,} files of {turns} turns ({mb:.1f} MB of MCAP) -> {n:,} .rrd "
          f"({rrd_mb:.1f} MB); each job in a fresh process.\n")
    print("| job | seconds | x read | peak RSS MB | x read |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for name, r in (("read one at a time (baseline)", base), ("read all, kept", held),
                    (f"dalog view, first {min(n, RECYCLE)} files, --jobs 1", first),
                    (f"dalog view ... --save DIR/ --jobs 1 ({n:,} .rrd)", built)):
        print(f"| {name} | {r['wall']:.2f} | {r['wall'] / base['wall']:.2f} | "
              f"{r['rss_mb']:.0f} | {r['rss_mb'] / base['rss_mb']:.2f} |")
    print(f"| dalog view ... --save DIR/ --jobs 2 | {two['wall']:.2f} | "
          f"{two['wall'] / base['wall']:.2f} | {two['rss_mb']:.0f} | "
          f"{two['rss_mb'] / base['rss_mb']:.2f} |")
    ok = built["rss_mb"] <= 1.25 * first["rss_mb"]
    print(f"\ntarget: view peak RSS over {n:,} files <= 1.25 x over {min(n, RECYCLE)} "
          f"(one worker's lifetime): {'met' if ok else 'NOT met'}")


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        _child(sys.argv[2], sys.argv[3], sys.argv[4:])
        return
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--turns", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sessions", type=int, default=200)
    ap.add_argument("--quick", action="store_true", help="1,000 turns, one run, 20 sessions")
    args = ap.parse_args()
    turns, repeat, n = ((1_000, 1, 20) if args.quick
                        else (args.turns, args.repeat, args.sessions))
    one_session(turns, repeat)
    many_sessions(n, 150)


if __name__ == "__main__":
    main()
