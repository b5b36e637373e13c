"""Coverage-guided fuzzing of dalog's MCAP reader or its protocol line parser (atheris,
libFuzzer): ``make fuzz`` (FUZZ_SECONDS per target, default 900), ``.ci/run`` runs each
for 45 s.

    python tests/fuzz/run.py mcap|lines SECONDS

The corpus starts from the seeds: the MCAP conformance inputs, the committed recordings
and the hostile files of tests/hostile.py (mcap); the protocol's own lines (lines). An
input that raises anything but a DalogError, takes over 10 s or over 2 GB is a crash:
libFuzzer writes it to tests/fuzz/crashes/ and stops with a non-zero status; copy it into
tests/fuzz/regressions/<target>/, where tests/fuzz/test_regressions.py runs it for ever.
Prints libFuzzer's final statistics (executions, coverage).
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))


def seeds(target: str, into: Path) -> int:
    """Copy the seeds of ``target`` into the corpus folder ``into``; how many."""
    n = 0
    if target == "mcap":
        files = [*sorted((ROOT / "tests" / "data" / "mcap-conformance").rglob("*.mcap")),
                 *sorted((ROOT / "recordings").glob("*.mcap"))]
        import hostile

        with tempfile.TemporaryDirectory() as tmp:
            files += list(hostile.corpus(Path(tmp)).values())
            for f in files:
                if f.stat().st_size <= 1 << 20:
                    shutil.copy(f, into / f"seed-{n}")
                    n += 1
    else:
        for f in sorted((HERE / "seeds" / "lines").glob("*")):
            shutil.copy(f, into / f"seed-{n}")
            n += 1
    for f in sorted((HERE / "regressions" / target).glob("*")):
        shutil.copy(f, into / f"regression-{f.name}")
        n += 1
    return n


def main() -> None:
    import atheris

    target, seconds = sys.argv[1], int(sys.argv[2])
    with atheris.instrument_imports(include=["dalog"]):
        import dalog.errors
        import dalog.mcap
        import dalog.record.drivers.jsonl
        import dalog.record.drivers.study._station
        import dalog.record.session
        import dalog.reduce.check  # noqa: F401

        import targets
    crashes = HERE / "crashes"
    crashes.mkdir(exist_ok=True)
    corpus = Path(tempfile.mkdtemp(prefix=f"dalog-fuzz-{target}-"))
    n = seeds(target, corpus)
    print(f"fuzzing {target} for {seconds} s from {n} seeds", flush=True)
    atheris.Setup([sys.argv[0], str(corpus), f"-max_total_time={seconds}", "-timeout=10",
                   "-rss_limit_mb=2048", "-print_final_stats=1", "-max_len=262144",
                   f"-artifact_prefix={crashes}/{target}-"], targets.TARGETS[target])
    atheris.Fuzz()


if __name__ == "__main__":
    main()
