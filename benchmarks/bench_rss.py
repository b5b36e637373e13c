"""Peak memory of the read commands against the size of the recording (issues 11, 12).

Recordings of 10^4, 10^5 and 10^6 turns (a stepwise learner answering a fixed teacher, 7
messages a turn, written bulk, group by group as they are made: the generator streams
too). Each command runs in its own child process (``python -m dalog ...``); its peak RSS
is the child's ``ru_maxrss``, taken by ``benchmarks/peak_rss.py`` (which starts it, so
that the benchmark's own memory is not counted in it). A streaming command's peak stays flat: the
interpreter, its imports and a bounded working set, whatever the file's size; one that
holds the session grows with it. ``python -c pass`` with dalog's imports is the floor.

Commands: ``info``, ``verify``, ``replay``, ``recover`` (the MCAP layer's), and
``export``, ``sweep``, ``table outcomes``, ``diff`` (a file against itself), up to
``--others-max`` turns; the target of every one is under 300 MB at 10^6 turns, not
growing with the file.

Run: ``.venv/bin/python benchmarks/bench_rss.py [--quick] [--turns 10000,100000,1000000]
[--others-max N] [--keep DIR] [--only export,table]`` (``--quick``: 10^3 and 10^4 turns).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from dalog.learners import make_start
from dalog.mcap import RecordingWriter
from dalog.record.session import SessionCore
from dalog.world import default_world

LIMIT_MB = 300
TEACHER = (("apple", "ringo da yo", 1), ("banana", "banana desu ka", 1),
           ("apple", "ringo desu ne", -1), ("banana", "banana da yo", 1))


def make_recording(path: Path, turns: int) -> None:
    """``turns`` turns of a real stepwise learner, written group by group (bounded)."""
    start = make_start("stepwise", None, seed=11, world=default_world(), participant="rss",
                       metadata={"benchmark": "bench_rss"})
    core = SessionCore(start)
    t = 1_700_000_000 * 10**9
    with RecordingWriter(path, mode="bulk", overwrite=True, validate=False) as writer:
        writer.write(start, t)
        for turn in range(turns):
            obj, text, value = TEACHER[turn % len(TEACHER)]
            for events in (core.perceive(obj, "simulated"), core.hear(text)):
                t += 10**9
                for e in events:
                    writer.write(e, t)
            for e in core.reward(value if turn % 7 else -value, latency_s=0.5):
                writer.write(e, t)
        for e in core.end("completed"):
            writer.write(e, t)


def peak_rss_mb(args: list[str], cwd: Path) -> tuple[float, float, int]:
    """(peak RSS in MB, seconds, exit status) of ``python ARGS`` in a child, started
    through ``benchmarks/peak_rss.py`` (so this process's own size is not counted)."""
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, str(Path(__file__).with_name("peak_rss.py")),
                           sys.executable, *args], cwd=cwd, capture_output=True, text=True)
    took = time.perf_counter() - t0
    kb, code = (int(x) for x in proc.stdout.split())
    if code != 0:
        print(f"{' '.join(args)}: exit {code}: {proc.stderr[-300:]}", file=sys.stderr)
    return kb / 1024, took, code


def commands(path: Path, out: Path) -> dict[str, list[str]]:
    dalog = ["-m", "dalog"]
    return {
        "info": [*dalog, "info", str(path)],
        "verify": [*dalog, "verify", str(path)],
        "replay": [*dalog, "replay", str(path), "-o", str(out / "replayed.mcap"),
                   "--set", "alpha=0.2", "--force"],
        "recover": [*dalog, "recover", str(path), "-o", str(out / "recovered.mcap"),
                    "--force"],
        "export": [*dalog, "export", str(path), "-o", str(out / "tables"), "--force"],
        "sweep": [*dalog, "sweep", str(path), "--grid", "alpha=0.1:0.3:3", "-o",
                  str(out / "sweep.parquet"), "--force"],
        "table": [*dalog, "table", "outcomes", str(path)],
        "diff": [*dalog, "diff", str(path), str(path)],
    }


MINE = ("info", "verify", "replay", "recover")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--turns", default=None, help="comma-separated; default 10^4..10^6")
    parser.add_argument("--others-max", type=int, default=100_000,
                        help="largest recording for export, sweep, table (default 10^5)")
    parser.add_argument("--quick", action="store_true", help="10^3 and 10^4 turns")
    parser.add_argument("--keep", default=None, help="folder for the recordings (reused)")
    parser.add_argument("--only", default=None,
                        help="comma-separated commands to run (default: all)")
    args = parser.parse_args()
    sizes = ([int(x) for x in args.turns.split(",")] if args.turns else
             [1_000, 10_000] if args.quick else [10_000, 100_000, 1_000_000])
    root = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(args.keep) if args.keep else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        floor, _, _ = peak_rss_mb(["-c", "import dalog.cli, dalog.mcap, polars, numpy"], root)
        rows: list[tuple[int, float, dict[str, tuple[float, float, int] | None]]] = []
        for turns in sizes:
            path = folder / f"rss-{turns}.mcap"
            if not path.exists():
                t0 = time.perf_counter()
                make_recording(path, turns)
                print(f"{path.name}: {time.perf_counter() - t0:.0f} s to generate",
                      file=sys.stderr)
            cmds = commands(path, folder)
            got: dict[str, tuple[float, float, int] | None] = {}
            only = set(args.only.split(",")) if args.only else set(cmds)
            for name, cmd in cmds.items():
                got[name] = (peak_rss_mb(cmd, root) if name in only and (
                    name in MINE or turns <= args.others_max) else None)
                print(f"{turns} {name} {got[name]}", file=sys.stderr)
            rows.append((turns, path.stat().st_size / 1e6, got))
    names = list(commands(Path("x"), Path("y")))
    print(f"Peak RSS (MB) of each command in a child process; floor (python with dalog's "
          f"imports): {floor:.0f} MB. Target for {', '.join(MINE)}: under {LIMIT_MB} MB at "
          "10^6 turns, flat in the file size. Seconds in brackets; - : not run (above "
          "--others-max); an exit status other than 0 is shown.\n")
    print("| turns | file MB | " + " | ".join(names) + " |")
    print("|---:|---:|" + "---:|" * len(names))
    for turns, mb, got in rows:
        cells = []
        for name in names:
            value = got[name]
            if value is None:
                cells.append("-")
                continue
            rss, took, code = value
            mark = f" (exit {code})" if code else ""
            cells.append(f"{rss:.0f} ({took:.1f} s){mark}")
        print(f"| {turns:,} | {mb:.1f} | " + " | ".join(cells) + " |")
    largest = rows[-1][2]
    for group in (MINE, ("export", "sweep", "table", "diff")):
        worst = max((v[0] for k, v in largest.items() if k in group and v is not None),
                    default=0)
        if worst:
            verdict = "met" if worst < LIMIT_MB else "NOT met"
            print(f"\ntarget (< {LIMIT_MB} MB for {', '.join(group)} at {rows[-1][0]:,} "
                  f"turns): {verdict} (worst {worst:.0f} MB)")


if __name__ == "__main__":
    main()
