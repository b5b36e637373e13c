"""``dalog sweep``: grid parsing, one row per (file, parameter set), columns, bad input."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from dalog.errors import ParameterError
from dalog.events import Decision, Perception, Reward, SessionStart, StateSplit
from dalog.mcap import read_events, write_recording
from dalog.reduce.fold import derive_with_report
from dalog.replay._sweep_output import columns, tidy_columns
from dalog.replay.files import final_probabilities
from dalog.replay.sweep import parse_grid, sweep_files
from dalog.world import default_world

from sessions import record_session


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("sweep")
    return {"stepwise": record_session(d / "s.mcap", learner="stepwise", turns=60, seed=1),
            "switching": record_session(d / "w.mcap", learner="switching", turns=60, seed=2)}


def _start(path: Path) -> SessionStart:
    s = next(iter(read_events(path)))
    assert isinstance(s, SessionStart)
    return s


# --------------------------------------------------------------------------- grid


def test_a_range_is_n_evenly_spaced_values_from_a_to_b_inclusive() -> None:
    (ax,) = parse_grid(["alpha=0.05:0.3:6"])
    assert ax.name == "alpha" and ax.is_range
    np.testing.assert_allclose(ax.values, [0.05, 0.1, 0.15, 0.2, 0.25, 0.3], atol=1e-15)
    assert ax.values[0] == 0.05 and ax.values[-1] == 0.3


def test_a_comma_list_keeps_its_values_and_option_names() -> None:
    a, b = parse_grid(["tau=0.08,0.16, 0.32", "split_init=copy,zero"])
    assert (a.name, a.values, a.is_range) == ("tau", ("0.08", "0.16", "0.32"), False)
    assert (b.name, b.values) == ("split_init", ("copy", "zero"))


@pytest.mark.parametrize("item", ["alpha", "alpha=", "=0.1", "alpha=0.1:0.2",
                                  "alpha=a:0.2:3", "alpha=0.1:0.2:x", "alpha=0.1:0.2:0",
                                  "alpha=0.1,,0.2", "alpha=0.1:0.2:3:4"])
def test_a_grid_that_does_not_parse_is_a_parameter_error(item: str) -> None:
    with pytest.raises(ParameterError, match="does not parse"):
        parse_grid([item])


def test_a_parameter_given_twice_is_an_error() -> None:
    with pytest.raises(ParameterError, match="'alpha' is given twice"):
        parse_grid(["alpha=0.1", "alpha=0.2"])


# --------------------------------------------------------------------------- rows


def test_one_row_per_file_and_combination_with_mixed_learners(
        files: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "r.parquet"
    summary = sweep_files([files["stepwise"], files["switching"]],
                          ["alpha=0.05:0.3:3", "tau=0.08,0.32"], out, progress=False,
                          layout="wide")
    df = pl.read_parquet(out)
    assert summary.rows == df.height == 2 * 3 * 2
    assert df.select("file", "alpha", "tau").unique().height == 12
    assert df.group_by("learner").len().sort("learner").rows() == [
        ("stepwise", 6), ("switching", 6)]
    # parameters not in the grid keep each file's recorded values
    assert df.filter(pl.col("learner") == "stepwise")["split_threshold"].unique().to_list() \
        == [_start(files["stepwise"]).params["split_threshold"]]
    assert df.filter(pl.col("learner") == "switching")["split_threshold"].null_count() == 6


def test_rows_agree_with_the_scalar_teacher_forced_replay(files: dict[str, Path],
                                                          tmp_path: Path) -> None:
    path = files["stepwise"]
    out = tmp_path / "r.parquet"
    sweep_files([path], ["alpha=0.1,0.25", "split_threshold=0.6,0.9"], out, progress=False,
                layout="wide")
    df = pl.read_parquet(out)
    events = list(read_events(path))
    for row in df.iter_rows(named=True):
        params = {"alpha": row["alpha"], "split_threshold": row["split_threshold"]}
        stream, report = derive_with_report(events, params=params, forced=True)
        assert row["divergences"] == report.count
        assert row["first_divergence_turn"] == report.first_turn
        splits = {(e.block, e.parent): e.turn for e in stream if isinstance(e, StateSplit)}
        for block in ("motion", "speech"):
            for p in ("yo", "ne", "ka"):
                assert row[f"split_{block}_{p}"] == splits.get((block, p))
        final = final_probabilities(stream)
        assert row["p_motion_ka_nod"] == pytest.approx(final[("motion", "ka", "nod")],
                                                       abs=1e-12)
        for state in ("ka_yes", "ka_no"):
            want = final.get(("motion", state, "shake"))
            got = row[f"p_motion_{state}_shake"]
            assert (got is None) == (want is None)
            if want is not None:
                assert got == pytest.approx(want, abs=1e-12)


def test_split_threshold_above_every_chosen_probability_gives_null_split_columns(
        files: dict[str, Path], tmp_path: Path) -> None:
    path = files["stepwise"]
    events = list(read_events(path))
    high = 0.9999
    chosen = [d.blocks[b].probabilities[d.blocks[b].action]
              for d in (e for e in derive_with_report(events, params={"split_threshold": high},
                                                      forced=True)[0]
                        if isinstance(e, Decision)) for b in ("motion", "speech")]
    assert max(chosen) < high  # so no detection is possible at that threshold
    out = tmp_path / "r.parquet"
    sweep_files([path], [f"split_threshold=0.6,{high}"], out, progress=False, layout="wide")
    df = pl.read_parquet(out).sort("split_threshold")
    split_cols = [c for c in df.columns if c.startswith(("split_motion_", "split_speech_"))]
    assert len(split_cols) == 6
    low, top = df.row(0, named=True), df.row(1, named=True)
    assert all(top[c] is None for c in split_cols) and top["policy_change_turn"] is None
    assert any(low[c] is not None for c in split_cols) and low["policy_change_turn"] is not None
    # unsplit children never exist: null; criterion of ka needs the split: null
    assert top["p_motion_ka_yes_nod"] is None and top["criterion_motion_ka"] is None
    assert top["p_motion_ka_nod"] is not None


def test_results_read_with_polars_and_have_the_documented_columns(
        files: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "r.parquet"
    sweep_files([files["switching"], files["stepwise"]], ["alpha=0.1,0.2"], out,
                progress=False, layout="wide")
    df = pl.read_parquet(out)
    world = default_world()
    assert df.columns == list(columns([("switching", world), ("stepwise", world)]))
    assert dict(df.schema) == columns([("switching", world), ("stepwise", world)])
    for name in ("file", "participant", "learner", "seed", "turns", "alpha", "tau",
                 "split_threshold", "split_init", "recall_threshold", "divergences",
                 "first_divergence_turn", "policy_change_turn", "memory_right",
                 "p_motion_ka_yes_nod", "p_motion_ka_no_shake", "p_speech_ne_yes_nee",
                 "p_memory_apple_banana_consistent", "p_process_ka_recall",
                 "p_memory_apple_banana", "split_motion_ka", "split_speech_ne",
                 "criterion_motion_ka", "criterion_process_yo", "criterion_speech_ne"):
        assert name in df.columns, name
    assert df.schema["split_motion_ka"] == pl.Int64 and df.schema["alpha"] == pl.Float64
    assert df.schema["split_init"] == pl.String
    mem = df["memory_right"]
    assert ((mem >= 0) & (mem <= 1)).all()


def test_memory_right_counts_pairs_judged_as_the_world_says(files: dict[str, Path],
                                                            tmp_path: Path) -> None:
    out = tmp_path / "r.parquet"
    sweep_files([files["stepwise"]], [], out, progress=False, layout="wide")
    row = pl.read_parquet(out).row(0, named=True)
    true = {(p.object, p.word) for p in default_world().true_pairs}
    world = default_world()
    right = [(row[f"p_memory_{o}_{w}_consistent"] > 0.5) == ((o, w) in true)
             for o in world.objects for w in world.words]
    assert row["memory_right"] == pytest.approx(sum(right) / len(right))


def test_csv_output_when_the_name_ends_in_csv(files: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "r.csv"
    sweep_files([files["stepwise"]], ["tau=0.1,0.2"], out, progress=False, layout="wide")
    assert pl.read_csv(out).height == 2


# --------------------------------------------------------------------------- CLI


def _cli(*args: str | Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "CI": "1"}
    return subprocess.run([sys.executable, "-m", "dalog", "sweep", *map(str, args)],
                          capture_output=True, text=True, env=env, timeout=120)


def test_cli_writes_the_results_and_force_overwrites(files: dict[str, Path],
                                                     tmp_path: Path) -> None:
    out = tmp_path / "r.parquet"
    proc = _cli(files["stepwise"], files["switching"], "--grid", "alpha=0.05:0.3:6",
                "--grid", "tau=0.08,0.16,0.32", "-o", out)
    assert proc.returncode == 0, proc.stderr
    # tidy rows: stepwise 57 (block, state, action) rows per set, switching 18
    assert f"{18 * (57 + 18)} rows (2 files x 18 parameter sets)" in proc.stdout
    assert proc.stderr == ""
    assert pl.read_parquet(out).height == 18 * (57 + 18)
    proc = _cli(files["stepwise"], "--grid", "tau=0.1", "-o", out, "--force", "--wide")
    assert proc.returncode == 0, proc.stderr
    assert pl.read_parquet(out).height == 1


@pytest.fixture(scope="module")
def no_start(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("bad") / "no-start.mcap"
    write_recording(p, [(Perception(seq=0, turn=1, object="apple", source="simulated"), 1),
                        (Reward(seq=1, turn=1, value=1, judged_turn=1), 2)])
    return p


@pytest.mark.parametrize(("case", "grid", "needle"), [
    ("unknown parameter", ["alpha=0.1", "beta=1,2"],
     "unknown parameter 'beta': valid names are alpha, tau, q_init"),
    ("value out of range", ["alpha=0:1:3"], "'alpha' = 0.0 is out of range"),
    ("option not known", ["split_init=copy,half"], "'split_init' = 'half' is not an option"),
    ("grid does not parse", ["alpha=0.1:0.3"], "grid 'alpha=0.1:0.3' does not parse"),
    ("learner lacks the parameter", ["split_threshold=0.7"],
     "w.mcap: learner 'switching' has no parameter 'split_threshold'"),
    ("option of the other learner", ["memory_update=both"],
     "w.mcap: parameter 'memory_update' = 'both' is not an option"),
    ("no session start", ["alpha=0.1"], "no-start.mcap"),
])
def test_cli_bad_input_is_one_line_nonzero_and_writes_nothing(
        files: dict[str, Path], no_start: Path, tmp_path: Path, case: str,
        grid: list[str], needle: str) -> None:
    out = tmp_path / "r.parquet"
    inputs = [files["stepwise"], files["switching"]]
    if case == "no session start":
        inputs.append(no_start)
    args: list[str | Path] = [*inputs, *(x for g in grid for x in ("--grid", g)), "-o", out]
    proc = _cli(*args)
    assert proc.returncode != 0
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("dalog: error: "), proc.stderr
    assert needle in lines[0]
    if case == "no session start":
        assert "session start" in lines[0]
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # no temporary file left either


def test_cli_refuses_an_existing_output_without_force(files: dict[str, Path],
                                                      tmp_path: Path) -> None:
    out = tmp_path / "r.parquet"
    out.write_bytes(b"keep me")
    proc = _cli(files["stepwise"], "--grid", "alpha=0.1", "-o", out)
    assert proc.returncode != 0
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and "already exists (use --force" in lines[0]
    assert out.read_bytes() == b"keep me"


# --------------------------------------------------------------------------- tidy, jobs, bounds


def test_tidy_rows_have_one_fixed_schema_and_agree_with_the_wide_layout(
        files: dict[str, Path], tmp_path: Path) -> None:
    grid = ["alpha=0.1,0.3", "tau=0.08,0.16"]
    tidy, wide = tmp_path / "t.parquet", tmp_path / "w.parquet"
    sweep_files([files["stepwise"], files["switching"]], grid, tidy, progress=False)
    sweep_files([files["stepwise"], files["switching"]], grid, wide, progress=False,
                layout="wide")
    t, w = pl.read_parquet(tidy), pl.read_parquet(wide)
    assert dict(t.schema) == tidy_columns()  # whatever the learners
    world = default_world()
    per_set = {"stepwise": len(world.objects) * len(world.words) * 2 + 9 * 3 + 9 * 2,
               "switching": 3 * 2 + 3 * 2 + len(world.objects) * len(world.words)}
    assert t.group_by("learner", "set").len().sort("learner", "set")["len"].to_list() == \
        [per_set["stepwise"]] * 4 + [per_set["switching"]] * 4
    # every row of a set carries that set's parameters and outcomes
    assert t.group_by("file", "set").agg(pl.col("alpha").n_unique(),
                                         pl.col("divergences").n_unique()
                                         ).select(pl.exclude("file", "set")).max().row(0) \
        == (1, 1)
    for row in w.iter_rows(named=True):
        mine = t.filter((pl.col("file") == row["file"]) & (pl.col("alpha") == row["alpha"])
                        & (pl.col("tau") == row["tau"]))
        assert mine["divergences"].unique().to_list() == [row["divergences"]]
        if row["learner"] == "stepwise":
            got = mine.filter((pl.col("block") == "motion") & (pl.col("state") == "ka_yes")
                              & (pl.col("action") == "nod"))["p"].item()
            assert got == row["p_motion_ka_yes_nod"]
            split = mine.filter((pl.col("block") == "motion") & (pl.col("state") == "yo")
                                )["split_turn"].unique().to_list()
            assert split == [row["split_motion_yo"]]
        else:
            got = mine.filter((pl.col("block") == "process") & (pl.col("state") == "ne")
                              & (pl.col("action") == "recall"))["p"].item()
            assert got == row["p_process_ne_recall"]
            crit = mine.filter((pl.col("block") == "speech") & (pl.col("state") == "ne")
                               )["criterion_turn"].unique().to_list()
            assert crit == [row["criterion_speech_ne"]]


@pytest.mark.parametrize("layout", ["tidy", "wide"])
def test_two_worker_processes_write_the_same_bytes_as_one(
        files: dict[str, Path], tmp_path: Path, layout: str) -> None:
    grid = ["alpha=0.05:0.3:7", "q_init=0,-0.2"]
    args = ([files["stepwise"], files["switching"]], grid)
    one, two = tmp_path / "1.parquet", tmp_path / "2.parquet"
    # blocks of 3 sets: 5 tasks per file, so the two workers interleave
    sweep_files(*args, one, progress=False, jobs=1, block=3,  # type: ignore[arg-type]
                layout=layout)  # type: ignore[arg-type]
    sweep_files(*args, two, progress=False, jobs=2, block=3,  # type: ignore[arg-type]
                layout=layout)  # type: ignore[arg-type]
    assert one.read_bytes() == two.read_bytes()
    assert pl.read_parquet(one).height > 0


def test_blocks_of_a_file_give_the_rows_of_one_block(files: dict[str, Path],
                                                     tmp_path: Path) -> None:
    grid = ["alpha=0.05:0.3:5", "tau=0.1,0.2,0.3"]
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    sweep_files([files["stepwise"]], grid, a, progress=False, block=4)
    sweep_files([files["stepwise"]], grid, b, progress=False, block=1000)
    assert pl.read_parquet(a).equals(pl.read_parquet(b))


def test_a_grid_over_the_maximum_is_one_line_before_any_work(files: dict[str, Path],
                                                            tmp_path: Path) -> None:
    out = tmp_path / "r.parquet"
    proc = _cli(files["stepwise"], "--grid", "alpha=0.01:1:1000000000", "-o", out)
    assert proc.returncode != 0
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and "at most 10,000,000" in lines[0], proc.stderr
    proc = _cli(files["stepwise"], "--grid", "alpha=0.01:1:5000", "--grid",
                "tau=0.01:1:5000", "-o", out)
    assert proc.returncode != 0 and "25,000,000 combinations" in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_force_never_writes_onto_an_input_not_even_through_a_hard_link(
        files: dict[str, Path], tmp_path: Path) -> None:
    src = tmp_path / "in.mcap"
    src.write_bytes(files["stepwise"].read_bytes())
    link = tmp_path / "link.parquet"
    os.link(src, link)
    before = src.read_bytes()
    proc = _cli(src, "--grid", "alpha=0.1", "-o", link, "--force")
    assert proc.returncode != 0 and "is an input recording" in proc.stderr
    assert src.read_bytes() == before


def test_an_output_that_is_a_symlink_is_replaced_not_written_through(
        files: dict[str, Path], tmp_path: Path) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    out = tmp_path / "r.parquet"
    out.symlink_to(victim)
    proc = _cli(files["stepwise"], "--grid", "alpha=0.1", "-o", out, "--force")
    assert proc.returncode == 0, proc.stderr
    assert victim.read_text() == "keep me"
    assert not out.is_symlink() and pl.read_parquet(out).height == 57
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.parquet", "victim.txt"]
