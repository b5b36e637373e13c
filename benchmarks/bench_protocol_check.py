"""The cost of the protocol check on every read: a typed pass over a recording with the
check (what every command does) against the same pass without it, in the same run.

    .venv/bin/python benchmarks/bench_protocol_check.py [FILE] [--repeat N]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from dalog.mcap import open_recording

ROOT = Path(__file__).resolve().parents[1]


def _pass(path: Path, repeat: int, checked: bool) -> float:
    t = time.perf_counter()
    for _ in range(repeat):
        for _ in open_recording(path)._messages(False, (), warn=False, checked=checked):
            pass
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("file", nargs="?", type=Path,
                    default=ROOT / "recordings" / "staged-stepwise.mcap")
    ap.add_argument("--repeat", type=int, default=30)
    args = ap.parse_args()
    _pass(args.file, 2, True)  # warm up
    plain = min(_pass(args.file, args.repeat, False) for _ in range(3))
    checked = min(_pass(args.file, args.repeat, True) for _ in range(3))
    print(f"{args.file.name}: {args.repeat} typed passes, best of 3: unchecked "
          f"{plain:.3f} s, checked {checked:.3f} s, ratio {checked / plain:.2f}")


if __name__ == "__main__":
    main()
