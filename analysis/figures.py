"""The paper's figures from the recordings, as PDF and PNG (``dalog.figures``).

Writes into DIR (default ``analysis/out/``):

* ``fig3``: Fig. 3, the Yes−No walk per particle and P(recall) (green) of the switching
  learner with the ``staged`` teacher (after the paper's Experiment 1 long group, P2);
* ``fig8``, ``fig9``, ``fig10``: Figs. 8-10, P(nod) and P(shake) for ka of the stepwise
  learner with the ``no-from-start`` (after S12), ``tightening`` (S1) and ``patient``
  (S9) teachers;
* ``table2``: Table II as a heat map over every recording in FOLDER;
* ``learning`` (only with simulated sessions, see ``run_all.py``): P(correct response)
  across seeds, median and 5-95 % band per persona.

Run: ``.venv/bin/python analysis/figures.py [FOLDER] [--out-dir DIR] [--format pdf,png]``.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from pathlib import Path

import polars as pl
from _common import DEFAULT_FOLDER, recordings, run

from dalog import figures as fg
from dalog.commands.table import read_tables
from dalog.errors import DalogError

#: figure -> (recording in FOLDER, builder arguments); the paper's Figs. 3 and 8-10.
SESSIONS: Mapping[str, tuple[str, dict[str, object]]] = {
    "fig3": ("staged-switching.mcap", {}),
    "fig8": ("no-from-start-stepwise.mcap", {"particle": "ka"}),
    "fig9": ("tightening-stepwise.mcap", {"particle": "ka"}),
    "fig10": ("patient-stepwise.mcap", {"particle": "ka"}),
}


def build(folder: Path, out_dir: Path, *, formats: Sequence[str] = ("pdf", "png"),
          simulated: dict[str, pl.DataFrame] | None = None) -> list[Path]:
    """Write every figure; returns the files written."""
    files = recordings(folder)
    by_name = {f.name: f for f in files}
    written: list[Path] = []
    for name, (recording, kwargs) in SESSIONS.items():
        path = by_name.get(recording)
        if path is None:
            raise DalogError(f"{folder}: has no {recording} (needed for {name})")
        tabs = read_tables([path])
        fig = (fg.fig3(tabs) if name == "fig3"
               else fg.fig_curves(tabs, **kwargs))  # type: ignore[arg-type]
        written += fg.save(fig, fg.outputs(out_dir / name, formats))
    written += fg.save(fg.table2(read_tables(files)), fg.outputs(out_dir / "table2", formats))
    if simulated is not None:
        written += fg.save(fg.learning_curves(simulated),
                           fg.outputs(out_dir / "learning", formats))
    return written


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("folder", nargs="?", type=Path, default=DEFAULT_FOLDER)
    ap.add_argument("--out-dir", type=Path, default=Path(__file__).parent / "out")
    ap.add_argument("--format", default="pdf,png")
    args = ap.parse_args()
    for p in build(args.folder, args.out_dir, formats=args.format.split(",")):
        print(p)


if __name__ == "__main__":
    run(main)
