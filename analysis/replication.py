"""How close the model comes to the paper, and under which teacher: replication with the
personas as written, the fit of what the paper leaves out, replication under the fit, and
the answer (what is reproduced, what only under an unreported teacher behaviour, what
under no setting in the declared ranges), in one report.

1. ``dalog replicate`` with the personas as written and the default learners (docs/MODEL.md),
   ``--seeds`` seeds (0 ..): Table II's CRPS skill, every claim, the persona checks.
2. ``dalog fit`` (``--trials`` candidates per experiment on ``--fit-seeds`` seeds from
   1000): the declared unknowns (``dalog/data/unknowns.json``) at the paper's alpha 0.1 and
   tau 0.16, chosen on the fit half (odd-numbered participants; every other claim).
3. ``dalog replicate`` under the fit, on the seeds of 1 (not the fit's); for every claim
   that holds neither as written nor under the fit, a search aimed at it alone
   (``--reach-trials`` candidates, :mod:`dalog.replication.reach`), and one for S1-ka-94
   and S9-ka-105 together; each best setting is simulated again on the seeds of 1:
   reachable alone, or out of reach within the declared ranges with the best value
   reached.
4. The labelled second fit with alpha and tau free within 20 %, and its replication.

Writes ``replication.md``, the Table II rows (with the proper scores) as
``replication.parquet`` (as written) and ``replication_fitted.parquet``, and the fit's
values as ``fit.json`` (``dalog replicate --fit analysis/out/fit.json``) into
``--out-dir`` (default ``analysis/out/``).

Run: ``.venv/bin/python analysis/replication.py [--seeds N] [--fit-seeds M] [--trials T]
[--quick] [--out-dir DIR] [--jobs J]`` (``--quick``: 6 trials, for tests).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import msgspec
from _common import run

from dalog.replication.claims import CLAIMS
from dalog.replication.fit import FitResult, fit, resolve_values
from dalog.replication.reach import confirm, reach
from dalog.replication.replicate import Replication, replicate
from dalog.replication.report import markdown
from dalog.replication.simulation_files import write_frame, write_text
from dalog.replication.verdict import missing, summary_table, verdict
from dalog.run.parallel import Executor, make_executor

QUICK_TRIALS = 6
#: The headline of Experiment 2, searched together: S1 and S9 learned ka by their ends.
HEADLINE = ("S1-ka-94", "S9-ka-105")


def _under(fr: FitResult, seeds: int, ex: Executor, label: str) -> Replication:
    """Replication under a fit's values (its personas and learner parameters)."""
    return replicate(seeds=seeds, executor=ex, values=resolve_values(fr.values()),
                     label=label)


def build(seeds: int, fit_seeds: int, trials: int, jobs: int | None, out: Path,
          reach_trials: int = 80) -> str:
    ex = make_executor(jobs)
    try:
        t0 = time.perf_counter()
        written = replicate(seeds=seeds, executor=ex,
                            label="the personas as written and the default parameters")
        t1 = time.perf_counter()
        headline = fit(trials=trials, seeds=fit_seeds, executor=ex)
        t2 = time.perf_counter()
        fitted = _under(headline, seeds, ex, "the fit (alpha 0.1, tau 0.16)")
        by = {c.key: c for c in CLAIMS}
        (e2,) = [e for e in headline.experiments if e.experiment == 2]
        groups = [[by[k]] for k in missing(written, fitted)] + [[by[k] for k in HEADLINE]]
        reaches = confirm(reach(groups, e2.space, trials=reach_trials, seeds=fit_seeds,
                                first_seed=headline.first_seed, executor=ex),
                          e2.space, seeds=seeds, first_seed=0, executor=ex)
        t3 = time.perf_counter()
        free = fit(trials=trials, seeds=fit_seeds, executor=ex, free_alpha_tau=True)
        fitted_free = _under(free, seeds, ex, "the second fit (alpha and tau free within "
                                              "20 %)")
        t4 = time.perf_counter()
    finally:
        ex.close()
    out.mkdir(parents=True, exist_ok=True)
    write_frame(written.table2_frame(), out / "replication.parquet")
    write_frame(fitted.table2_frame(), out / "replication_fitted.parquet")
    write_text(msgspec.json.format(msgspec.json.encode(headline.to_file()), indent=2)
               .decode() + "\n", out / "fit.json")
    return ("# Replication of Matsushima et al. by simulation\n\n"
            "The question: under which teacher behaviour, and which unreported parameters, "
            "does this model reproduce the paper, and where can it not? The fit chooses on "
            "the fit half only: the odd-numbered Experiment 1 participants (Table II) and "
            "every other Experiment 2 claim in the paper's order (first, third, ...). Both "
            "splits were fixed before any fit was run; the held-out half is only reported. "
            "alpha and tau stay at the paper's 0.1 and 0.16 in the headline fit.\n\n"
            + verdict(written, fitted, headline, "##", reaches) + "\n"
            + markdown(written) + "\n" + headline.markdown() + "\n" + markdown(fitted)
            + "\n## The second fit: alpha and tau free within 20 %\n\n"
            + summary_table(written, fitted_free) + "\n" + free.markdown("###")
            + f"\n_replicate {t1 - t0:.1f} s, fit {t2 - t1:.1f} s, replicate (fit) and the "
              f"searches aimed at single claims {t3 - t2:.1f} s, second fit and its "
              f"replication {t4 - t3:.1f} s_\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--fit-seeds", type=int, default=50)
    ap.add_argument("--trials", type=int, default=300)
    ap.add_argument("--reach-trials", type=int, default=80)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--out-dir", type=Path, default=Path(__file__).parent / "out")
    args = ap.parse_args()
    text = build(args.seeds, args.fit_seeds, QUICK_TRIALS if args.quick else args.trials,
                 args.jobs, args.out_dir, QUICK_TRIALS if args.quick else args.reach_trials)
    (args.out_dir / "replication.md").write_text(text)
    print(args.out_dir / "replication.md")


if __name__ == "__main__":
    run(main)
