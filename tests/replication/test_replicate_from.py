"""``dalog replicate --from DATASET``: Table II scored on a dataset's sessions."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dalog.mcap import write_recording
from dalog.replication.from_dataset import replicate_from
from dalog.replication.replicate import learner_params, run, table2
from dalog.replication.simulate import simulate
from dalog.run.parallel import Serial
from dalog.tables import dataset as ds
from dalog.teachers.batch import ParamSets

ENV = {**os.environ, "CI": "1", "COLUMNS": "200"}
SEEDS = range(3, 6)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("sims")
    paths = []
    for persona in ("P2", "P7"):
        for seed in SEEDS:
            path = folder / f"{persona}-{seed}.mcap"
            write_recording(path, simulate(persona, "switching", seed=seed), mode="bulk")
            paths.append(path)
    # left out: a stepwise session of an Experiment 1 persona, a session of another teacher
    for name, persona, learner in (("x1", "P2", "stepwise"), ("x2", "patient", "switching")):
        path = folder / f"{name}.mcap"
        write_recording(path, simulate(persona, learner, seed=1, turns=20), mode="bulk")
        paths.append(path)
    root = folder / "sessions.dataset"
    ds.append(root, paths)
    return root


def test_a_dataset_of_simulated_sessions_gives_replicates_own_table_ii(dataset: Path) -> None:
    # Protects the meaning of --from: the Table II cells of recorded sessions are those
    # replicate computes by simulating the same personas and seeds itself.
    got = replicate_from(dataset)
    params = learner_params({}, (1,))
    arrays = {lrn: ParamSets.from_dicts(lrn, [p]) for lrn, p in params.items()}
    runs = run(["P2", "P7"], arrays, SEEDS.start, len(SEEDS), Serial())
    want = table2(runs, ["P2", "P7"])
    assert got.table is not None
    assert got.table.participants == want.participants and got.table.cells == want.cells
    for field in ("paper", "median", "lo", "hi"):
        np.testing.assert_allclose(getattr(got.table, field), getattr(want, field),
                                   rtol=0, atol=1e-9, err_msg=field)
    assert got.seeds == len(SEEDS)
    assert "6 of 8 scored" in got.label


def test_replicate_from_on_the_command_line(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "t2.parquet"
    proc = subprocess.run([sys.executable, "-m", "dalog", "replicate", "--from", str(dataset),
                           "--table", str(out)], capture_output=True, text=True, env=ENV)
    assert proc.returncode == 0, proc.stderr
    assert "Table II" in proc.stdout and "P7" in proc.stdout
    import polars as pl

    assert set(pl.read_parquet(out)["participant"]) == {"P2", "P7"}
    bad = subprocess.run([sys.executable, "-m", "dalog", "replicate", "--from",
                          str(tmp_path / "none")], capture_output=True, text=True, env=ENV)
    assert bad.returncode != 0 and bad.stderr.count("\n") == 1
    assert "no such dataset" in bad.stderr
