"""``make soak``, the read half: N hostile files x every read command, as real processes.

The files are those of tests/hostile.py and, for the rest of N, seeded mutations of a
valid live recording and a valid bulk one (bytes flipped, cut, a range duplicated or
zeroed). Every read command (tests/read_commands.py) runs over every file with a timeout.
Counted: runs, tracebacks, hangs (timeouts), disagreements (files that some commands
accept and others refuse; recover is apart: it writes what the others accept), copies
recover wrote that a reader refuses, and the peak RSS of any run.

    python tests/soak_reads.py --files 60 [--seed 0] [--timeout 120]
"""

from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import hostile
from read_commands import DALOG, READ_COMMANDS, argv

AGREEING = sorted(set(READ_COMMANDS) - {"recover"})


def mutate(data: bytes, rng: random.Random) -> bytes:
    b = bytearray(data)
    kind = rng.choice(["flip", "cut", "dup", "zero", "flips"])
    if kind == "flip":
        b[rng.randrange(8, len(b))] ^= 1 << rng.randrange(8)
    elif kind == "flips":
        for _ in range(rng.randint(2, 20)):
            b[rng.randrange(8, len(b))] ^= 1 << rng.randrange(8)
    elif kind == "cut":
        b = b[:rng.randrange(8, len(b))]
    elif kind == "dup":
        i = rng.randrange(8, len(b))
        j = min(len(b), i + rng.randint(1, 2000))
        b[j:j] = b[i:j]
    else:
        i = rng.randrange(8, len(b))
        b[i:i + rng.randint(1, 500)] = bytes(min(len(b) - i, 500))
    return bytes(b)


def run(args: list[str], timeout: float) -> tuple[int | None, str, int]:
    """(exit status or None on a hang, stderr, peak RSS in KiB) of one run."""
    env = {**os.environ, "CI": "1"}
    env.pop("DALOG_LENIENT", None)
    proc = subprocess.Popen([*DALOG, *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            err = proc.stderr.read() if proc.stderr else ""
            return os.waitstatus_to_exitcode(status), err, usage.ru_maxrss
        time.sleep(0.02)
    proc.kill()
    _, _, usage = os.wait4(proc.pid, 0)
    return None, "", usage.ru_maxrss


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=120)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    t0 = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        files = hostile.corpus(folder / "hostile")
        bases = [files["valid"].read_bytes(), files["torn-tail"].read_bytes()]
        for i in range(max(0, args.files - len(files))):
            path = folder / f"mutant-{i}.mcap"
            path.write_bytes(mutate(rng.choice(bases), rng))
            files[path.stem] = path
        runs = tracebacks = hangs = disagree = bad_copies = 0
        peak = 0
        for name, path in files.items():
            verdicts = {}
            for command in READ_COMMANDS:
                out = folder / "out" / name / command
                out.mkdir(parents=True)
                code, err, rss = run(argv(command, path, out), args.timeout)
                runs += 1
                peak = max(peak, rss)
                if code is None:
                    hangs += 1
                    print(f"{name} {command}: hang (over {args.timeout:.0f} s)", flush=True)
                    continue
                if "Traceback" in err:
                    tracebacks += 1
                    print(f"{name} {command}: traceback\n{err[-1500:]}", flush=True)
                verdicts[command] = code == 0
            agreeing = {verdicts[c] for c in AGREEING if c in verdicts}
            if len(agreeing) > 1:
                disagree += 1
                print(f"{name}: commands disagree: {verdicts}", flush=True)
            copy = folder / "out" / name / "recover" / "rec.mcap"
            if copy.exists():
                code, err, _ = run(["verify", str(copy)], args.timeout)
                if code != 0:
                    bad_copies += 1
                    print(f"{name}: recover's copy fails verify: {err.strip()}", flush=True)
    print(f"files {len(files)}, runs {runs}, tracebacks {tracebacks}, hangs {hangs}, "
          f"disagreements {disagree}, recovered copies failing verify {bad_copies}, "
          f"peak RSS {peak / 1024:.0f} MiB, {time.time() - t0:.0f} s")
    return 1 if tracebacks or hangs or disagree or bad_copies else 0


if __name__ == "__main__":
    sys.exit(main())
