"""``python -m dalog.learners.batch.warm`` (run by ``make venv``) compiles every kernel
signature that ``dalog sweep`` uses, so that the first sweep after an install loads
numba's cache instead of compiling.

Protects: after :func:`warm`, sweeping a recording of each learner (tidy and wide, at
several grid sizes) compiles nothing new: every numba dispatcher of the batch kernels has
the signatures warm gave it. Run in a fresh process, so that what other tests compiled
does not count. The check itself is shown able to fail: a sweep without warm first does
compile.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

SCRIPT = """
import json, sys
from numba.core.registry import CPUDispatcher
from dalog.learners.batch import _jit as jit, vexp
from dalog.learners.batch import _stepwise_loops as stepwise_loops
from dalog.learners.batch import _switching_loops as switching_loops
from dalog.learners.batch.warm import warm
from dalog.replay.sweep import sweep_files

def signatures():
    # every dispatcher once, under the module that defines it (loops import jit's)
    return {f"{v.py_func.__module__}.{k}": sorted(map(str, v.signatures))
            for m in (jit, stepwise_loops, switching_loops, vexp)
            for k, v in vars(m).items() if isinstance(v, CPUDispatcher)}

first = sys.argv[1] == "warm"
if first:
    warm()
before = signatures()
out = sys.argv[2]
for i, (name, grid) in enumerate([
        ("tightening-stepwise", ["alpha=0.05:0.3:10", "tau=0.08:0.32:10"]),
        ("tightening-switching", ["alpha=0.05:0.3:10", "tau=0.08:0.32:10"]),
        ("staged-stepwise", ["split_threshold=0.6,0.9", "consistency=greedy,sample"]),
        ("patient-switching", ["memory_update=always,memorize_only"])]):
    for layout in ("tidy", "wide"):
        sweep_files([f"recordings/{name}.mcap"], grid, f"{out}/{i}-{layout}.parquet",
                    progress=False, layout=layout, jobs=1)
print(json.dumps({"before": before, "after": signatures()}))
"""


def _signatures(tmp_path: Path, mode: str) -> dict[str, dict[str, list[str]]]:
    proc = subprocess.run([sys.executable, "-c", SCRIPT, mode, str(tmp_path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out: dict[str, dict[str, list[str]]] = json.loads(proc.stdout.splitlines()[-1])
    return out


def test_after_warm_a_sweep_of_either_learner_compiles_nothing(tmp_path: Path) -> None:
    seen = _signatures(tmp_path, "warm")
    compiled = {k for k, v in seen["before"].items() if v}
    # what a sweep calls from Python: each learner's program (the loops it calls are
    # compiled into it)
    assert {"dalog.learners.batch._stepwise_loops.program",
            "dalog.learners.batch._switching_loops.program"} <= compiled
    assert seen["after"] == seen["before"]


def test_without_warm_the_sweep_does_compile(tmp_path: Path) -> None:
    """The control: the same sweeps in a process that did not warm add signatures."""
    seen = _signatures(tmp_path, "cold")
    assert sum(map(len, seen["before"].values())) == 0
    assert sum(map(len, seen["after"].values())) > 0
