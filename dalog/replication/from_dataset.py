"""``dalog replicate --from DATASET``: Table II scored on recorded sessions, not simulated.

Decision (also in ``docs/DATA.md``, "Replication from a dataset"): the sessions of a
dataset (``dalog export --dataset``: simulated by ``dalog simulate --runs``, or real ones)
are scored
against the paper's Table II exactly as ``dalog replicate`` scores its own simulation.
A session counts for the participant named by its ``teacher`` (the persona a simulation
was made with, in the session's metadata) when that is an Experiment 1 participant and the
session's learner is the switching learner; every other session is left out (and counted
in the report's label). A cell's values are each session's key action probability at the
end of the session (its block's last Q snapshot: :func:`dalog.analysis.outcomes`), one
per session in seed order; the median and the 5-95 % interval are taken over them. The
Experiment 2 claims need the closed loop's per-turn measures and are not scored from a
dataset. The whole computation is one lazy polars query per batch of sessions of the
dataset (:meth:`dalog.tables.dataset.Dataset.batches`), so memory is bounded by a batch.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from dalog import analysis as an
from dalog.analysis import batches as by
from dalog.errors import DatasetError
from dalog.replication.replicate import F64, Replication, table2
from dalog.tables import dataset as ds
from dalog.teachers.persona import TABLE2_CELLS, participant_names

#: (block, state, action) -> cell name
_CELL_OF = {v: k for k, v in TABLE2_CELLS.items()}


def cells_of(data: ds.Dataset) -> pl.DataFrame:
    """One row per scored session and Table II cell: teacher, seed, file, cell, p."""
    exp1 = participant_names(1)
    keys = pl.DataFrame([(b, s, a, c) for (b, s, a), c in _CELL_OF.items()],
                        schema=["block", "state", "action", "cell"], orient="row")
    sessions = (data.scan("sessions").filter(pl.col("learner") == "switching",
                                             pl.col("teacher").is_in(exp1))
                .select("file", "teacher", "seed"))

    def batch(b: an.Tables) -> pl.DataFrame:
        return (an.outcomes(b).lazy().join(keys.lazy(), on=["block", "state", "action"])
                .join(sessions, on="file")
                .select("teacher", "seed", "file", "participant", "cell", "p")
                .collect())

    return by.across(batch, data.batches()).sort("teacher", "seed", "file", "cell")


def runs_of(cells: pl.DataFrame) -> dict[str, dict[str, F64]]:
    """persona -> cell -> values (1, sessions) in seed order, the shape
    :func:`dalog.replication.replicate.table2` reads (a session without a cell's snapshot: NaN, so
    that cell's interval holds nothing)."""
    out: dict[str, dict[str, F64]] = {}
    for (teacher,), rows in cells.group_by("teacher", maintain_order=True):
        wide = rows.pivot("cell", index=["seed", "file"], values="p").sort("seed", "file")
        out[str(teacher)] = {
            c: (wide[c].fill_null(np.nan) if c in wide.columns else
                pl.Series([np.nan] * wide.height)).to_numpy().astype(np.float64)[None, :]
            for c in TABLE2_CELLS}
    return out


def replicate_from(source: str | Path) -> Replication:
    """Table II of the dataset at ``source``'s Experiment 1 sessions, scored."""
    data = ds.open_dataset(source)
    runs = runs_of(cells_of(data))
    if not runs:
        raise DatasetError(f"{source}: no session of an Experiment 1 participant with the "
                           "switching learner (teacher P1..P14 in its metadata)")
    names = [n for n in participant_names(1) if n in runs]
    sizes = [r[next(iter(TABLE2_CELLS))].shape[1] for r in runs.values()]
    total = data.scan("sessions").select(pl.len()).collect().item()
    label = (f"the sessions of {source} ({sum(sizes):,} of {total:,} scored: Experiment 1 "
             "participants, switching learner)")
    return Replication(seeds=min(sizes), first_seed=0, params={}, table=table2(runs, names),
                       label=label)
