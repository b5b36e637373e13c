"""dalog replicate: scores, halves, persona checks, reproducibility, bad input."""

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
from dalog.replication.replicate import half_of, learner_params, replicate, table2
from dalog.replication.report import markdown
from dalog.run.parallel import Serial, make_executor
from dalog.teachers.persona import TABLE2_CELLS
from dalog.teachers.unknowns import builtin_unknowns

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
    assert markdown(a) == markdown(b)
    assert a.table2_frame().equals(b.table2_frame())
    c = replicate(seeds=6, first_seed=4, executor=Serial())
    assert markdown(c) != markdown(a)


def test_table2_rows_scores_and_the_counts_agree() -> None:
    rep = replicate(seeds=8, experiments=(1,), executor=Serial())
    df = rep.table2_frame()
    assert df.schema == pl.Schema({"participant": pl.String(), "cell": pl.String(),
                                   "paper": pl.Float64(), "median": pl.Float64(),
                                   "lo": pl.Float64(), "hi": pl.Float64(),
                                   "crps": pl.Float64(), "null_crps": pl.Float64(),
                                   "interval_score": pl.Float64(),
                                   "percentile": pl.Float64()})
    assert df.height == 84 and df["participant"].n_unique() == 14
    row = df.filter((pl.col("participant") == "P2") & (pl.col("cell") == "ne nee")).row(
        0, named=True)
    assert row["paper"] == 0.004 and row["lo"] <= row["median"] <= row["hi"]
    inside = int(df.select(((pl.col("lo") <= pl.col("paper")) & (pl.col("paper")
                                                                  <= pl.col("hi"))).sum()).item())
    assert rep.scores()["table2"] == (inside, 84) and rep.counts()["inside"] == inside
    sharp = df.filter((pl.col("lo") <= pl.col("paper")) & (pl.col("paper") <= pl.col("hi"))
                      & (pl.col("hi") - pl.col("lo") < 0.3)).height
    assert rep.counts()["sharp"] == sharp
    fit_half = df.filter(pl.col("participant").str.extract(r"(\d+)").cast(pl.Int64) % 2 == 1)
    assert rep.scores()["table2 (fit)"][1] == fit_half.height == 42
    k = rep.skills["all"]
    assert k.value == pytest.approx(1 - df["crps"].mean() / df["null_crps"].mean())
    assert k.lo <= k.value <= k.hi and set(rep.skills) >= {"fit", "held-out", "yo none"}
    text = markdown(rep)
    assert "Experiment 2" not in text and "CRPS skill" in text and str(k) in text


def test_table2_quantiles_are_over_seeds() -> None:
    """Median and 5-95 % of 21 seeds' values 0.00, 0.05, ..., 1.00: 0.5, 0.05, 0.95."""
    x = np.linspace(0, 1, 21)[None, :]
    runs = {"P1": {c: x for c in TABLE2_CELLS}}
    t = table2(runs, ["P1"])
    assert t.median[0] == pytest.approx([0.5] * 6)
    assert t.lo[0] == pytest.approx([0.05] * 6) and t.hi[0] == pytest.approx([0.95] * 6)
    # P1's paper values 0.003, 0.989, 0.018, 0.947, 0.992, 0.989: only 0.947 is inside
    assert t.inside[0].tolist() == [False, False, False, True, False, False]


def test_claims_are_split_into_halves_by_claim() -> None:
    rep = replicate(seeds=4, experiments=(2,), executor=Serial())
    fit_keys = {c.claim.key for c in rep.claims["fit"]}
    held = {c.claim.key for c in rep.claims["held-out"]}
    assert fit_keys == {c.key for c in cl.CLAIMS if c.half == "fit"}
    assert not fit_keys & held and len(fit_keys | held) == len(cl.CLAIMS)
    assert {c.claim.key for c in rep.persona_checks} >= {"S12-sixteen", "short-yes-only"}
    assert "P2-fig3a-walk" not in {c.claim.key for c in rep.persona_checks}  # no Exp. 1


def test_the_personas_do_what_the_paper_reports_of_the_teachers() -> None:
    rep = replicate(seeds=10, executor=Serial())
    held = {c.claim.key: bool(c.holds[0]) for c in rep.persona_checks}
    for key in ("P2-fig3a-walk", "P2-fig3a-no-ne-first", "short-yes-only", "S6-one-no",
                "S12-sixteen", "middle-fewer-than-S12", "S1-S12-yes-early",
                "tightening-not-others", "long-no-from-beginning",
                "S1-documented-tightening"):
        assert held[key], key


def test_a_set_replication_is_headed_by_what_was_set() -> None:
    rep = replicate(seeds=2, experiments=(2,), overrides={"split_threshold": "0.7"},
                    executor=Serial())
    assert markdown(rep).startswith("## Replication under the parameters split_threshold=0.7")
    assert rep.params["stepwise"]["split_threshold"] == 0.7


def test_fitted_values_change_the_personas_and_the_learner() -> None:
    u = builtin_unknowns().by_name()
    base = replicate(seeds=4, experiments=(2,), executor=Serial())
    moved = replicate(seeds=4, experiments=(2,), executor=Serial(),
                      values={u["e2.long.ka_share"]: 0.7, u["e2.split_threshold"]: 0.6})
    assert moved.params["stepwise"]["split_threshold"] == 0.6
    a = {c.claim.key: float(c.value[0]) for c in base.claims[None]}
    b = {c.claim.key: float(c.value[0]) for c in moved.claims[None]}
    assert a["S1-ka-94"] != b["S1-ka-94"]


def test_overrides_go_to_the_learners_that_have_them() -> None:
    p = learner_params({"alpha": "0.2", "recall_threshold": "0.3"})
    assert p["switching"]["alpha"] == 0.2 == p["stepwise"]["alpha"]
    assert p["switching"]["recall_threshold"] == 0.3 and "recall_threshold" not in p["stepwise"]
    with pytest.raises(ParameterError, match="unknown parameter 'speed'"):
        learner_params({"speed": "1"})


def test_cli_replicate_writes_report_and_table(tmp_path: Path) -> None:
    out, table = tmp_path / "r.md", tmp_path / "t.parquet"
    proc = _run("replicate", "--seeds", "4", "-e", "1", "-o", str(out), "--table", str(table),
                "--jobs", "1")
    assert proc.returncode == 0, proc.stderr
    assert "CRPS skill against the mismatched-participant null" in proc.stdout
    assert out.read_text() in proc.stdout + "\n"
    assert pl.read_parquet(table).height == 84


@pytest.mark.parametrize(("args", "message"), [
    (["replicate", "--seeds", "0"], "--seeds"),
    (["replicate", "--seeds", str(10**9)], "--seeds must be in [1, 100,000]"),
    (["replicate", "--set", "speed=2"], "unknown parameter 'speed'"),
    (["replicate", "--set", "alpha=7"], "alpha"),
    (["replicate", "-e", "3"], "unknown experiment 3"),
    (["fit", "--trials", "0"], "--trials"),
    (["fit", "--trials", str(10**6)], "--trials must be in [1, 100,000]"),
    (["fit", "--unknowns", "/nonexistent/u.json"], "cannot read unknowns file"),
    (["replicate", "--fit", "/nonexistent/f.json"], "cannot read fit file"),
    (["replicate", "-o", "/nonexistent/dir/r.md"], "does not exist"),
    (["fit", "-o", "/nonexistent/dir/f.md"], "does not exist"),
])
def test_cli_bad_input_is_one_line(args: list[str], message: str) -> None:
    proc = _run(*args)
    assert proc.returncode != 0
    assert len(proc.stderr.strip().splitlines()) == 1 and message in proc.stderr, proc.stderr
