"""dalog replicate and dalog fit: scores, halves, reproducibility, bad input."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from dalog.errors import ParameterError
from dalog.replication import claims as cl
from dalog.replication.fit import BANDS, fit, plan
from dalog.replication.replicate import half_of, learner_params, replicate, table2
from dalog.run.parallel import Serial, make_executor

DALOG = [sys.executable, "-m", "dalog"]
ENV = {**os.environ, "CI": "1", "COLUMNS": "200"}


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*DALOG, *args], capture_output=True, text=True, env=ENV,
                          timeout=300)


def test_the_halves_are_the_odd_and_the_even_numbered_participants() -> None:
    assert [half_of(f"P{i}") for i in (1, 2, 13, 14)] == ["fit", "held-out", "fit",
                                                           "held-out"]
    assert half_of("S11") == "fit" and half_of("S12") == "held-out"
    with pytest.raises(ParameterError):
        half_of("tightening")


def test_a_replication_is_the_same_report_bit_for_bit_whatever_the_executor() -> None:
    a = replicate(seeds=6, first_seed=3, executor=Serial())
    ex = make_executor(2)
    try:
        b = replicate(seeds=6, first_seed=3, executor=ex)
    finally:
        ex.close()
    assert a.markdown() == b.markdown()
    assert a.table2_frame().equals(b.table2_frame())
    c = replicate(seeds=6, first_seed=4, executor=Serial())
    assert c.markdown() != a.markdown()


def test_table2_rows_and_the_score_agree() -> None:
    rep = replicate(seeds=8, experiments=(1,), executor=Serial())
    df = rep.table2_frame()
    assert df.schema == pl.Schema({"participant": pl.String(), "cell": pl.String(),
                                   "paper": pl.Float64(), "median": pl.Float64(),
                                   "lo": pl.Float64(), "hi": pl.Float64()})
    assert df.height == 84 and df["participant"].n_unique() == 14
    row = df.filter((pl.col("participant") == "P2") & (pl.col("cell") == "ne nee")).row(
        0, named=True)
    assert row["paper"] == 0.004 and row["lo"] <= row["median"] <= row["hi"]
    inside = int(df.select(((pl.col("lo") <= pl.col("paper")) & (pl.col("paper")
                                                                  <= pl.col("hi"))).sum()).item())
    assert rep.scores()["table2"] == (inside, 84)
    fit_half = df.filter(pl.col("participant").str.extract(r"(\d+)").cast(pl.Int64) % 2 == 1)
    assert rep.scores()["table2 (fit)"][1] == fit_half.height == 42
    assert "Experiment 2" not in rep.markdown()


def test_table2_quantiles_are_over_seeds() -> None:
    """Median and 5-95 % of 21 seeds' values 0.00, 0.05, ..., 1.00: 0.5, 0.05, 0.95."""
    x = np.linspace(0, 1, 21)[None, :]
    runs = {"P1": {c: x for c in cl.TABLE2_CELLS}}
    t = table2(runs, ["P1"])
    assert t.median[0] == pytest.approx([0.5] * 6)
    assert t.lo[0] == pytest.approx([0.05] * 6) and t.hi[0] == pytest.approx([0.95] * 6)
    # P1's paper values 0.003, 0.989, 0.018, 0.947, 0.992, 0.989: only 0.947 is inside
    assert t.inside[0].tolist() == [False, False, False, True, False, False]


def test_a_claim_is_evaluated_on_a_half_only_with_its_participants() -> None:
    claim = next(c for c in cl.CLAIMS if c.key == "S9-like-S12")
    assert claim.names_in(None) == ("S9", "S12")
    assert claim.names_in(("S1", "S9")) == ()  # S12 is held out: not evaluable here
    pooled = next(c for c in cl.CLAIMS if c.key == "short-nods")
    assert pooled.names_in(("S7", "S11", "S1")) == ("S7", "S11")
    runs = {"S9": {"ka@68": np.asarray([[0.2, 0.3, 0.4]])},
            "S12": {"ka@68": np.asarray([[0.1, 0.2, 0.9]])}}
    value, holds, margin = claim.evaluate(runs, ("S9", "S12"))
    assert value[0] == pytest.approx(0.1) and holds[0] and margin[0] == pytest.approx(0.05)


def test_overrides_go_to_the_learners_that_have_them() -> None:
    p = learner_params({"alpha": "0.2", "recall_threshold": "0.3"})
    assert p["switching"]["alpha"] == 0.2 == p["stepwise"]["alpha"]
    assert p["switching"]["recall_threshold"] == 0.3 and "recall_threshold" not in p["stepwise"]
    with pytest.raises(ParameterError, match="unknown parameter 'speed'"):
        learner_params({"speed": "1"})


def test_fit_chooses_by_the_fit_half_and_reports_both() -> None:
    res = fit(experiments=(1,), grid=["recall_threshold=0.2,0.4", "memory_update=always"],
              seeds=6, executor=Serial())
    (e,) = res.experiments
    assert e.sets == 2 and e.grid.size == 3  # the defaults come last
    best = e.best
    assert e.fit[best] == e.fit[:2].max()
    if e.fit[0] == e.fit[1]:
        assert e.tiebreak[best] == e.tiebreak[:2].max()
    assert e.score(best).of == (42, 42, 84)
    assert e.total[best] == e.fit[best] + e.held_out[best]
    sens = e.sensitivity()
    assert [(n, v) for n, v, _, _ in sens] == [("recall_threshold", 0.2),
                                               ("recall_threshold", 0.4),
                                               ("memory_update", "always")]
    assert [m for *_, m in sens] == [best == 0, best == 1, True]
    text = res.markdown()
    assert "held-out" in text and "Sensitivity" in text


def test_fit_is_the_same_whatever_the_executor() -> None:
    args = {"experiments": (2,), "grid": ["split_threshold=0.7,0.9"], "seeds": 4}
    ex = make_executor(2)
    try:
        assert fit(**args, executor=ex).markdown() == fit(**args,  # type: ignore[arg-type]
                                                          executor=Serial()).markdown()
    finally:
        ex.close()


@pytest.mark.parametrize(("grid", "message"), [
    (["recall_threshold="], "no values"),
    (["recall_threshold=0.1:0.5:0"], "at least 1"),
    (["recall_threshold=0:1.5:4"], "recall_threshold"),
    (["alpha=0.05,0.1"], "outside the band [0.08, 0.12]"),
    (["tau=0.3"], "outside the band"),
    (["speed=1,2"], "unknown parameter 'speed'"),
    (["split_threshold=0.5:0.9:1000000000"], "exceed the limit"),
    (["recall_threshold=0.1:0.9:400", "q_init=-0.5:0.5:400"], "160,000 parameter sets"),
    (["split_init=copy"], "names no parameter of the switching learner"),
])
def test_bad_grids_are_refused_before_any_work(grid: list[str], message: str) -> None:
    with pytest.raises(ParameterError, match=message.replace("[", r"\[").replace("(", r"\(")):
        plan((1,), grid, 50, 1000)
    assert BANDS["alpha"] == (0.08, 0.12)


def test_too_much_work_is_refused() -> None:
    with pytest.raises(ParameterError, match="session-turns"):
        plan((1,), ["recall_threshold=0.1:0.9:1000", "q_init=-0.5:0.5:50"], 100, 0)


def test_cli_replicate_writes_report_and_table(tmp_path: Path) -> None:
    out, table = tmp_path / "r.md", tmp_path / "t.parquet"
    proc = _run("replicate", "--seeds", "4", "-e", "1", "-o", str(out), "--table", str(table),
                "--jobs", "1")
    assert proc.returncode == 0, proc.stderr
    assert "Table II cells inside" in proc.stdout and out.read_text() in proc.stdout + "\n"
    assert pl.read_parquet(table).height == 84


@pytest.mark.parametrize(("args", "message"), [
    (["replicate", "--seeds", "0"], "--seeds"),
    (["replicate", "--seeds", str(10**9)], "--seeds must be in [1, 100,000]"),
    (["replicate", "--set", "speed=2"], "unknown parameter 'speed'"),
    (["replicate", "--set", "alpha=7"], "alpha"),
    (["replicate", "-e", "3"], "unknown experiment 3"),
    (["fit", "--grid", "recall_threshold=0:2:3"], "recall_threshold"),
    (["fit", "-e", "1", "--grid", "alpha=0.5"], "outside the band"),
    (["fit", "-e", "1", "--grid", "q_init=-1:1:1000000000"], "exceed the limit"),
    (["replicate", "-o", "/nonexistent/dir/r.md"], "does not exist"),
    (["fit", "-o", "/nonexistent/dir/f.md"], "does not exist"),
])
def test_cli_bad_input_is_one_line(args: list[str], message: str) -> None:
    proc = _run(*args)
    assert proc.returncode != 0
    assert len(proc.stderr.strip().splitlines()) == 1 and message in proc.stderr, proc.stderr
