"""The paper's figures from the recordings, as PDF and PNG (``dalog.figures``).

Writes into DIR (default ``analysis/out/``):

* ``fig3``: Fig. 3, the Yes−No walk per particle and P(recall) (green) of the switching
  learner with the ``staged`` teacher (after the paper's Experiment 1 long group, P2);
* ``fig8``, ``fig9``, ``fig10``: Figs. 8-10, P(nod) and P(shake) for ka of the stepwise
  learner with the S12 persona (simulated here, seed 1: no example recording is S12's),
  and the ``tightening`` (S1) and ``patient`` (S9) recordings;
* ``table2``: Table II as a heat map over every recording in FOLDER;
* ``learning``: P(correct response) of the stepwise learner across ``--learning-seeds``
  simulated sessions (seeds 1 ..) of the ``tightening`` (S1) and ``patient`` (S9)
  personas, median and 5-95 % band per turn (0 seeds: no figure);
* ``replication`` (``replication_fitted``): when DIR holds ``replication.parquet``
  (``replication_fitted.parquet``) from ``analysis/replication.py``, each Table II cell's
  paper value against the simulated median and 5-95 % interval.

Run: ``.venv/bin/python analysis/figures.py [FOLDER] [--out-dir DIR] [--format pdf,png]
[--learning-seeds N] [--turns T]``.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from pathlib import Path

import polars as pl
from _common import DEFAULT_FOLDER, recordings, run

from dalog import figures as fg
from dalog.errors import DalogError
from dalog.figures.data import read_replication
from dalog.tables.load import read_tables

LEARNING_PERSONAS = ("tightening", "patient")
LEARNING_SEEDS = 20  # the learning figure's seeds in run_all (at most its --seeds)
#: figure -> (recording in FOLDER, or "persona:<name>" for a session simulated here with
#: the stepwise learner, seed 1; builder arguments); the paper's Figs. 3 and 8-10.
SESSIONS: Mapping[str, tuple[str, dict[str, object]]] = {
    "fig3": ("staged-switching.mcap", {}),
    "fig8": ("persona:S12", {"particle": "ka"}),
    "fig9": ("tightening-stepwise.mcap", {"particle": "ka"}),
    "fig10": ("patient-stepwise.mcap", {"particle": "ka"}),
}


def simulated_session(persona: str, seed: int = 1) -> dict[str, pl.DataFrame]:
    """The export tables of one stepwise session of ``persona`` (its own length)."""
    from dalog.replication.simulate import simulate
    from dalog.tables.export import tables

    return tables(simulate(persona, "stepwise", seed=seed, participant=persona),
                  file=f"{persona}-stepwise.mcap")


def simulated_sessions(seeds: int, turns: int) -> dict[str, pl.DataFrame]:
    """The export tables of ``seeds`` stepwise sessions of each learning-curve persona."""
    from dalog.replication.simulate import simulate
    from dalog.tables.export import concat_tables, tables

    return concat_tables(
        tables(simulate(persona, "stepwise", seed=seed, turns=turns,
                        participant=f"{persona}-{seed:03d}"), file=f"{persona}-{seed:03d}.mcap")
        for persona in LEARNING_PERSONAS for seed in range(1, seeds + 1))


def build(folder: Path, out_dir: Path, *, formats: Sequence[str] = ("pdf", "png"),
          learning_seeds: int = 20, turns: int = 150) -> list[Path]:
    """Write every figure; returns the files written."""
    files = recordings(folder)
    by_name = {f.name: f for f in files}
    written: list[Path] = []
    for name, (recording, kwargs) in SESSIONS.items():
        if recording.startswith("persona:"):
            tabs = simulated_session(recording.removeprefix("persona:"))
        else:
            path = by_name.get(recording)
            if path is None:
                raise DalogError(f"{folder}: has no {recording} (needed for {name})")
            tabs = read_tables([path])
        fig = (fg.fig3(tabs) if name == "fig3"
               else fg.fig_curves(tabs, **kwargs))  # type: ignore[arg-type]
        written += fg.save(fig, fg.outputs(out_dir / name, formats))
    written += fg.save(fg.table2(read_tables(files)), fg.outputs(out_dir / "table2", formats))
    if learning_seeds > 0:
        written += fg.save(fg.learning_curves(simulated_sessions(learning_seeds, turns)),
                           fg.outputs(out_dir / "learning", formats))
    for name, note in (("replication", "default parameters (docs/MODEL.md)"),
                       ("replication_fitted", "fitted parameters (dalog fit)")):
        table = out_dir / f"{name}.parquet"
        if table.is_file():
            fig = fg.replication(read_replication(str(table)), source=table.name,
                                 note=f"simulated under the {note}")
            written += fg.save(fig, fg.outputs(out_dir / name, formats))
    return written


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("folder", nargs="?", type=Path, default=DEFAULT_FOLDER)
    ap.add_argument("--out-dir", type=Path, default=Path(__file__).parent / "out")
    ap.add_argument("--format", default="pdf,png")
    ap.add_argument("--learning-seeds", type=int, default=20)
    ap.add_argument("--turns", type=int, default=150)
    args = ap.parse_args()
    for p in build(args.folder, args.out_dir, formats=args.format.split(","),
                   learning_seeds=args.learning_seeds, turns=args.turns):
        print(p)


if __name__ == "__main__":
    run(main)
