"""Mutation scores per module, from the results ``make mutate`` left in ``mutants/``.

mutmut keeps, beside each mutated module, a ``.meta`` file with every mutant's exit code
(1: the tests failed, the mutant is killed; 0: it survived; 33/5: no selected test reaches
it; 36 and the SIGXCPU codes: the tests timed out; -9: they were still running one second
past the CPU limit and were killed, which mutmut calls "segfault"; all of these count as
killed, since the tests did not pass). The score of a module is
killed / (mutants - equivalent): the mutants listed in
``tests/mutation_equivalent.toml`` behave exactly like the code (each with the reason) and
no test could kill them. A listed mutant that no longer survives is reported, so the list
cannot go stale silently.

Run: ``python tests/mutation_scores.py [MUTANTS_DIR]``; exit 1 when a module is below the
goal (docs/TESTING.md).
"""

from __future__ import annotations

import json
import sys
import tomllib
from collections import Counter
from pathlib import Path

GOAL = 0.90
KILLED = {1, 3, 36, 37, 24, -24, 152, 255, -9, -11}
SURVIVED = {0}
NO_TESTS = {5, 33}
EQUIVALENT = Path(__file__).with_name("mutation_equivalent.toml")


def _module_of(key: str) -> str:
    """``dalog.learners.stepwise.xǁStepwiseǁ_reward__mutmut_3`` -> ``dalog.learners.stepwise``."""
    return key.rsplit(".x", 1)[0] if ".x" in key else key.rsplit(".", 1)[0]


def scores(mutants: Path, equivalent: dict[str, str]) -> tuple[list[dict[str, object]], list[str]]:
    rows = []
    stale = []
    for meta in sorted(mutants.rglob("*.py.meta")):
        data = json.loads(meta.read_text(encoding="utf-8"))
        codes: dict[str, int | None] = data["exit_code_by_key"]
        if not codes:
            continue
        module = _module_of(next(iter(codes)))
        count: Counter[str] = Counter()
        survivors = []
        for key, code in codes.items():
            if code in KILLED:
                count["killed"] += 1
            elif key in equivalent:
                count["equivalent"] += 1
            elif code in SURVIVED:
                count["survived"] += 1
                survivors.append(key)
            elif code in NO_TESTS:
                count["no tests"] += 1
                survivors.append(key)
            else:
                count["not run"] += 1
        stale += [key for key in equivalent if _module_of(key) == module
                  and (key not in codes or codes[key] in KILLED)]
        counted = len(codes) - count["equivalent"]
        rows.append({"module": module, "mutants": len(codes), **count,
                     "score": count["killed"] / counted if counted else 1.0,
                     "survivors": survivors})
    return rows, stale


def main(argv: list[str]) -> int:
    mutants = Path(argv[1] if len(argv) > 1 else "mutants")
    equivalent: dict[str, str] = {}
    if EQUIVALENT.exists():
        for reasons in tomllib.loads(EQUIVALENT.read_text(encoding="utf-8")).values():
            equivalent.update(reasons)
    rows, stale = scores(mutants, equivalent)
    if not rows:
        print(f"no mutation results in {mutants}/ (run make mutate)", file=sys.stderr)
        return 1
    print("| module | mutants | killed | survived | no test reaches | equivalent | score |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['module']} | {r['mutants']} | {r.get('killed', 0)} | "
              f"{r.get('survived', 0)} | {r.get('no tests', 0)} | {r.get('equivalent', 0)} | "
              f"{r['score']:.1%} |")
    for r in rows:
        for key in r["survivors"]:  # type: ignore[attr-defined]
            print(f"survived: {key}", file=sys.stderr)
    for key in stale:
        print(f"listed as equivalent but not surviving: {key}", file=sys.stderr)
    unrun = sum(int(r.get("not run", 0)) for r in rows)  # type: ignore[call-overload]
    if unrun:
        print(f"{unrun} mutants not run yet", file=sys.stderr)
    return 0 if all(float(r["score"]) >= GOAL for r in rows) and not unrun else 1  # type: ignore[arg-type]


if __name__ == "__main__":
    sys.exit(main(sys.argv))
