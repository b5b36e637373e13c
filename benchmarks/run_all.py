"""Run every benchmark and write their tables into BENCHMARKS.md.

Usage: ``make bench`` (or ``.venv/bin/python benchmarks/run_all.py [--quick] [NAME ...]``).

Each ``benchmarks/bench_*.py`` prints a markdown section (``## ...`` and a table) on
standard output. Speed is reported as ratios against a baseline measured in the same run,
because the machines are shared and noisy; absolute numbers are for orientation only.
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def _title(script: Path) -> str:
    """The first line of a bench script's docstring (its heading in BENCHMARKS.md)."""
    import ast

    doc = ast.get_docstring(ast.parse(script.read_text())) or script.stem
    return doc.splitlines()[0].rstrip(".")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="bench names (e.g. io learners); default all")
    ap.add_argument("--quick", action="store_true", help="smaller sizes, for a smoke run")
    ap.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"))
    args = ap.parse_args()
    scripts = sorted(HERE.glob("bench_*.py"))
    if args.names:
        scripts = [s for s in scripts if s.stem.removeprefix("bench_") in args.names]
    sections = []
    for script in scripts:
        cmd = [sys.executable, str(script), *(["--quick"] if args.quick else [])]
        print(f"running {script.name} ...", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
        took = time.perf_counter() - t0
        if proc.returncode != 0:
            sections.append(f"## {script.stem}\n\nFAILED:\n\n```\n{proc.stderr[-2000:]}\n```\n")
        else:
            body = proc.stdout.strip()
            if not body.startswith("#"):
                body = f"## {_title(script)}\n\n{body}"
            sections.append(body + f"\n\n_{script.name}: {took:.0f} s_\n")
    head = (
        "# Benchmarks\n\n"
        "Measured by `make bench` (`benchmarks/run_all.py`). Every figure that matters is a\n"
        "ratio against a baseline measured in the same run on the same machine; absolute\n"
        "rates are for orientation (shared, noisy machines: 2 cores).\n\n"
        f"Machine: {platform.machine()}, Python {platform.python_version()}, "
        f"{platform.system()}.\n\n"
    )
    Path(args.out).write_text(head + "\n".join(sections))
    print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
