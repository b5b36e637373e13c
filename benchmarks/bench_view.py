"""Benchmark of ``dalog view --save``: building the .rrd against reading the MCAP file.

A simulated 10,000-turn stepwise session (``dalog.simulate``, persona ``tightening``, the
real learner) is written once with ``dalog.mcap``; then, in the same run:

* read:  ``list(dalog.mcap.read_messages(path))`` (typed, validated events)
* build: ``dalog.view.save`` of those messages (fold, columns, ``send_columns``, the
  blueprint, the .rrd written and closed)

Target: build <= 3 x read. Run: ``.venv/bin/python benchmarks/bench_view.py [--turns N]
[--repeat R] [--quick]``. Prints a markdown table (best of R runs).
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

os.environ.setdefault("CI", "1")

from _timing import best

from dalog import view
from dalog.mcap import read_messages, write_recording
from dalog.simulate import simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--turns", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="1,000 turns, one run")
    args = ap.parse_args()
    turns, repeat = (1_000, 1) if args.quick else (args.turns, args.repeat)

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
    print(f"{turns:,} turns, {len(messages):,} events, MCAP {mcap_mb:.1f} MB -> "
          f".rrd {rrd_mb:.1f} MB; best of {repeat}.\n")
    print("| step | seconds | x read |")
    print("| --- | ---: | ---: |")
    print(f"| read MCAP (dalog.mcap.read_messages) | {read_s:.3f} | 1.00 |")
    print(f"| build .rrd (view.save) | {build_s:.3f} | {ratio:.2f} |")
    print(f"\ntarget: build <= 3 x read: {'met' if ratio <= 3 else 'NOT met'}")


if __name__ == "__main__":
    main()
