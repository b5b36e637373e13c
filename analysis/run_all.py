"""Run every analysis script on one folder of recordings; write markdown to analysis/out/.

Reproduces, from the recordings in FOLDER (default ``recordings/``): Table I
(``table1.md``), Table II at the end and after turn 68 (``table2.md``), Fig. 3
(``fig3.md`` and the series ``fig3_walk.csv``, ``fig3_recall.csv``), Figs. 8-10
(``curves.md``, ``curves_ka.csv``), and, by simulation (not from FOLDER): the tightening
ablation (``personas.md``; ``--seeds``, ``--turns``) and the replication of the paper
with the personas as written and under the fit of what the paper leaves out
(``replication.md``, ``replication.parquet``, ``fit.json``; ``--replicate-seeds``,
``--fit-seeds``, ``--trials``, ``--reach-trials``, ``--quick``); and the figures as PDF and PNG
(``figures.py``: ``fig3``, ``fig8``-``fig10``, ``table2``, ``learning`` from the simulated
personas, ``replication`` from ``replication.parquet``).

Run: ``.venv/bin/python analysis/run_all.py [FOLDER] [--out-dir DIR] [--seeds N]
[--turns T] [--replicate-seeds N] [--fit-seeds M] [--trials T] [--reach-trials R]
[--quick] [--no-personas]
[--no-replication]`` (default DIR: ``analysis/out/``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import curves
import fig3
import figures
import personas
import replication
import table1
import table2
from _common import DEFAULT_FOLDER, load, run

from dalog import analysis as an


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("folder", nargs="?", type=Path, default=DEFAULT_FOLDER)
    ap.add_argument("--out-dir", type=Path, default=Path(__file__).parent / "out")
    ap.add_argument("--seeds", type=int, default=200, help="seeds of the ablation")
    ap.add_argument("--turns", type=int, default=150, help="horizon of the ablation")
    ap.add_argument("--replicate-seeds", type=int, default=100)
    ap.add_argument("--fit-seeds", type=int, default=50)
    ap.add_argument("--quick", action="store_true", help="6 fit candidates (tests)")
    ap.add_argument("--no-personas", action="store_true", help="skip the ablation")
    ap.add_argument("--no-replication", action="store_true", help="skip replicate and fit")
    ap.add_argument("--trials", type=int, default=300, help="fit candidates per experiment")
    ap.add_argument("--reach-trials", type=int, default=80,
                    help="candidates of each search aimed at one claim")
    args = ap.parse_args()
    out: Path = args.out_dir
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    tabs = an.with_turns(load(args.folder))
    results = {
        "table1.md": table1.build(tabs),
        "table2.md": table2.build(tabs) + "\n" + table2.build(tabs, at_turn=68),
        "fig3.md": fig3.build(tabs, data=out),
        "curves.md": curves.build(tabs, data=out),
    }
    if not args.no_personas:
        sims = personas.simulate_all(args.seeds, args.turns)
        results["personas.md"] = personas.build_from(sims, turns=args.turns)
    if not args.no_replication:
        quick = replication.QUICK_TRIALS
        results["replication.md"] = replication.build(
            args.replicate_seeds, args.fit_seeds, quick if args.quick else args.trials, None,
            out, quick if args.quick else args.reach_trials)
    for name, text in results.items():
        (out / name).write_text(text)
        print(out / name)
    learning = 0 if args.no_personas else min(args.seeds, figures.LEARNING_SEEDS)
    for path in figures.build(args.folder, out, learning_seeds=learning,
                              turns=args.turns):
        print(path)
    print(f"done in {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    run(main)
