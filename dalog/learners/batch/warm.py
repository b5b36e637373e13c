"""Compile every batch kernel into numba's on-disk cache ahead of first use.

``python -m dalog.learners.batch.warm`` (run by ``make venv``, so by ``make demo`` and
``make test``) steps a short simulated session of each learner through :func:`run` in
every mode a command uses (with and without history, with and without per-decision
divergences, one shared seed and one seed per set). numba compiles each loop for the
argument types it meets, and ``cache=True`` (:mod:`.jit`) writes the machine code next to
the package, so the first ``dalog sweep`` or ``dalog fit`` after an install loads it
instead of compiling (docs/DEPENDENCIES.md, "No compile wait"). A later run loads the
cache and takes about a second; a changed kernel source is compiled again by numba itself.
"""

from __future__ import annotations

import sys
import time

from dalog.learners.batch import LEARNERS, ParamSets, compile_recording, run
from dalog.simulate import events_of, simulate

#: The simulated session each kernel is compiled on: long enough for splits and
#: a policy change, short enough to take no time to step.
TURNS = 40


def warm() -> list[str]:
    """Run each learner's kernel in every mode; the modes run, as ``learner:mode``."""
    done = []
    for learner in LEARNERS:
        prog = compile_recording(events_of(simulate("tightening", learner, seed=1,
                                                    turns=TURNS)))
        sets = ParamSets.from_grid(learner, {}, {"alpha": [0.1, 0.2]})
        for history in (False, True):
            for decisions in (False, True):
                run(prog, sets, history=history, decisions=decisions)
                done.append(f"{learner}:history={history},decisions={decisions}")
        run(prog, sets, seed=[1, 2])
        done.append(f"{learner}:seed per set")
    return done


def main() -> None:
    start = time.perf_counter()
    modes = warm()
    print(f"numba kernels compiled and cached ({len(modes)} runs, "
          f"{time.perf_counter() - start:.1f} s)", file=sys.stderr)


if __name__ == "__main__":
    main()
