"""How close the model comes to the paper: replication under the defaults, the fit, and
replication under the fitted parameters, in one report.

1. ``dalog replicate`` under the default parameters (docs/MODEL.md), ``--seeds`` seeds
   (0 ..): every Table II cell and every Sec. III-D claim, with the score.
2. ``dalog fit`` (default grids, ``--fit-seeds`` seeds from 1000): the best set by the
   fit half (odd-numbered participants), its score on the held-out half (even-numbered),
   the sensitivity table.
3. ``dalog replicate`` under the fitted parameters, on the same seeds as 1 (not the fit's).

Writes ``replication.md`` and the Table II rows (participant, cell, paper, median, lo,
hi) as ``replication.parquet`` (defaults) and ``replication_fitted.parquet`` into
``--out-dir`` (default ``analysis/out/``).

Run: ``.venv/bin/python analysis/replication.py [--seeds N] [--fit-seeds M] [--quick]
[--out-dir DIR] [--jobs J]`` (``--quick``: a two-value grid per experiment, for tests).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Mapping
from pathlib import Path

from _common import run

from dalog.replication.fit import fit
from dalog.replication.replicate import Replication, replicate
from dalog.replication.simulation_files import write_frame
from dalog.run.parallel import Executor, make_executor

QUICK_GRID = ("recall_threshold=0.3,0.4", "split_threshold=0.7,0.8")


def _verdicts(rep: Replication) -> str:
    checks = rep.claims.get(None, [])
    held = [c.claim.key for c in checks if c.holds[0]]
    return (f"- under {rep.label}: {rep.score_line()}; claims reproduced: "
            f"{', '.join(held) or 'none'}; not reproduced: "
            f"{', '.join(c.claim.key for c in checks if not c.holds[0]) or 'none'}\n")


def build(seeds: int, fit_seeds: int, quick: bool, jobs: int | None, out: Path) -> str:
    ex = make_executor(jobs)
    try:
        t0 = time.perf_counter()
        default = replicate(seeds=seeds, executor=ex)
        t1 = time.perf_counter()
        fitted_fit = fit(grid=QUICK_GRID if quick else (), seeds=fit_seeds, executor=ex)
        t2 = time.perf_counter()
        # each learner with its own fitted set (alpha, tau, q_init may differ)
        fitted = _replicate_each(seeds, fitted_fit.learner_params(), ex)
        t3 = time.perf_counter()
    finally:
        ex.close()
    out.mkdir(parents=True, exist_ok=True)
    write_frame(default.table2_frame(), out / "replication.parquet")
    write_frame(fitted.table2_frame(), out / "replication_fitted.parquet")
    return ("# Replication of Matsushima et al. by simulation\n\n"
            "What is reproduced and what is not, in short:\n\n"
            + _verdicts(default) + _verdicts(fitted) + "\n"
            + default.markdown() + "\n" + fitted_fit.markdown() + "\n" + fitted.markdown()
            + f"\n_replicate {t1 - t0:.1f} s, fit {t2 - t1:.1f} s, replicate (fitted) "
              f"{t3 - t2:.1f} s_\n")


def _replicate_each(seeds: int, params: Mapping[str, Mapping[str, object]],
                    ex: Executor) -> Replication:
    """Replication with each learner's own fitted set (alpha, tau, q_init included)."""
    one = replicate(seeds=seeds, experiments=(1,), overrides=_own(params, "switching"),
                    executor=ex, label="the fitted parameters")
    two = replicate(seeds=seeds, experiments=(2,), overrides=_own(params, "stepwise"),
                    executor=ex, label="the fitted parameters")
    return Replication(seeds=seeds, first_seed=0, params={**one.params, **two.params},
                       table=one.table, claims=two.claims, label="the fitted parameters")


def _own(params: Mapping[str, Mapping[str, object]], learner: str) -> dict[str, object]:
    """A learner's fitted set, without names only the other learner has."""
    from dalog.learners import get

    fields = set(get(learner).params_type.__struct_fields__)
    return {k: v for k, v in params[learner].items() if k in fields}


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--fit-seeds", type=int, default=50)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--out-dir", type=Path, default=Path(__file__).parent / "out")
    args = ap.parse_args()
    text = build(args.seeds, args.fit_seeds, args.quick, args.jobs, args.out_dir)
    (args.out_dir / "replication.md").write_text(text)
    print(args.out_dir / "replication.md")


if __name__ == "__main__":
    run(main)
