"""Peak Python heap of one dalog command, and where it was allocated (tracemalloc).

Run: ``.venv/bin/python benchmarks/python_heap.py table outcomes BIG.mcap -f csv -o t.csv
--force --jobs 1`` (``--jobs 1``: the command runs in this process, so its allocations
are traced). Prints, on stderr, the peak traced heap in MB and the six largest
allocation sites at the largest sampled moment (sampled every 3 s). Used to tell Python
objects from native memory (polars, arrow) when a command's RSS grows: compare with its
VmHWM from ``benchmarks/peak_rss.py``. Tracing slows the command about 8x.
"""

from __future__ import annotations

import contextlib
import sys
import threading
import tracemalloc
from typing import Any


def main(argv: list[str]) -> None:
    tracemalloc.start(8)
    best: list[Any] = [0, None]
    done = threading.Event()

    def sample() -> None:
        while not done.wait(3):
            current, _ = tracemalloc.get_traced_memory()
            if current > best[0]:
                best[0], best[1] = current, tracemalloc.take_snapshot()

    threading.Thread(target=sample, daemon=True).start()
    from dalog.cli import main as dalog_main

    with contextlib.suppress(SystemExit):
        dalog_main(argv)
    done.set()
    print(f"peak traced MB {tracemalloc.get_traced_memory()[1] / 2**20:.1f}", file=sys.stderr)
    if best[1] is not None:
        for stat in best[1].statistics("traceback")[:6]:
            print(f"{stat.size / 2**20:.1f} MB in {stat.count} blocks", file=sys.stderr)
            for line in stat.traceback.format()[-6:]:
                print("   ", line, file=sys.stderr)


if __name__ == "__main__":
    main(sys.argv[1:])
