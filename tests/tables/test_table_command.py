"""``dalog table`` on real (simulated) recordings, through a small app built by register."""

from __future__ import annotations

from pathlib import Path

import polars as pl
import pytest
import typer
from typer.testing import CliRunner

from dalog import analysis as an
from dalog.commands import _table as table
from dalog.errors import DalogError, OutputExistsError, ParameterError
from dalog.mcap import write_recording
from dalog.replication.simulate import simulate
from dalog.tables.export import concat_tables, tables

SESSIONS = [("tightening", "stepwise", 3, "zoe"), ("yes-only", "switching", 4, "amy"),
            ("no-from-start", "stepwise", 5, "max")]


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[Path], dict]:
    d = tmp_path_factory.mktemp("rec")
    files, per = [], []
    for persona, learner, seed, who in SESSIONS:
        stream = simulate(persona, learner, seed=seed, turns=40, participant=who)
        path = d / f"{who}.mcap"
        write_recording(path, stream)
        files.append(path)
        per.append(tables(stream, file=path.name))
    return files, concat_tables(per)


def app() -> typer.Typer:
    a = typer.Typer()

    @a.callback()
    def _root() -> None:
        """A test app."""

    table.register(a)
    return a


def run(*args: str) -> tuple[int, str, BaseException | None]:
    result = CliRunner().invoke(app(), ["table", *args])
    return result.exit_code, result.output, result.exception


def test_csv_of_utterances_is_table_one_sorted_by_participant(recordings: tuple) -> None:
    files, tabs = recordings
    code, out, exc = run("utterances", *map(str, files), "--format", "csv")
    assert code == 0, exc
    got = pl.read_csv(out.encode())
    assert got["participant"].to_list() == ["amy", "max", "zoe"]
    expected = an.utterance_table(tabs)
    assert got.select(expected.columns).rows() == expected.rows()
    assert set(got["group"]) <= {"short", "middle", "long"}


def test_outcomes_at_turn_in_markdown(recordings: tuple) -> None:
    files, _ = recordings
    code, out, exc = run("outcomes", *map(str, files), "--format", "markdown",
                         "--at-turn", "10")
    assert code == 0, exc
    lines = out.splitlines()
    assert lines[0].startswith("| file | participant | learner | turns | at_turn |")
    assert len(lines) == 2 + 3
    assert all("| 10 |" in line for line in lines[2:])
    assert "| amy.mcap | amy | switching | 40 | 10 | " in out


def test_rich_table_shows_one_table_per_learner(recordings: tuple) -> None:
    files, _ = recordings
    code, out, exc = run("outcomes", *map(str, files))
    assert code == 0, exc
    assert "outcomes: switching" in out and "outcomes: stepwise" in out


@pytest.mark.parametrize("what", ["curves", "tightening", "stages"])
def test_parquet_needs_out_and_refuses_to_overwrite(what: str, recordings: tuple,
                                                    tmp_path: Path) -> None:
    files, tabs = recordings
    code, _, exc = run(what, *map(str, files), "--format", "parquet")
    assert code != 0 and isinstance(exc, ParameterError)
    target = tmp_path / f"{what}.parquet"
    code, _, exc = run(what, *map(str, files), "--format", "parquet", "-o", str(target))
    assert code == 0, exc
    written = pl.read_parquet(target)
    fn = {"curves": an.curves, "tightening": an.tightening, "stages": an.stages}[what]
    assert written.height == fn(tabs).height > 0
    assert written.schema == fn(tabs).schema
    before = target.read_bytes()
    code, _, exc = run(what, *map(str, files), "--format", "parquet", "-o", str(target))
    assert isinstance(exc, OutputExistsError) and "--force" in str(exc)
    assert target.read_bytes() == before
    code, _, exc = run(what, *map(str, files), "--format", "parquet", "-o", str(target),
                       "--force")
    assert code == 0, exc


def test_errors_are_single_line_dalog_errors(recordings: tuple, tmp_path: Path) -> None:
    files, _ = recordings
    cases = [
        ["stages", str(tmp_path / "missing.mcap")],
        ["stages", str(files[0]), "--at-turn", "5"],
        ["stages", str(files[0]), str(files[0])],
        ["stages", str(files[0]), "-o", str(files[0]), "--format", "csv", "--force"],
    ]
    for args in cases:
        code, _, exc = run(*args)
        assert code != 0 and isinstance(exc, DalogError), args
        assert "\n" not in str(exc)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file")
    code, _, exc = run("utterances", str(bad))
    assert isinstance(exc, DalogError) and "\n" not in str(exc)


def test_stages_over_max_utterances_is_one_error_and_zero_lifts_the_limit(
        recordings: tuple) -> None:
    """The quadratic segmentation's limit (--max-utterances) names session and particle;
    0 is no limit; another table or a negative limit is refused before any reading."""
    files, tabs = recordings
    most = an.turns(tabs).group_by("file", "particle").len()["len"].max()
    assert isinstance(most, int) and most > 2
    code, _, exc = run("stages", *map(str, files), "--max-utterances", str(most - 1))
    assert isinstance(exc, ParameterError) and "\n" not in str(exc)
    assert "more than" in str(exc) and "utterances with '" in str(exc)
    assert any(f.name in str(exc) for f in files)
    for limit in (str(most), "0"):
        code, out, exc = run("stages", *map(str, files), "--max-utterances", limit,
                             "--format", "csv")
        assert code == 0, exc
        assert pl.read_csv(out.encode()).rows() == an.stages(tabs).rows()
    for args in (["utterances", "--max-utterances", "5"], ["stages", "--max-utterances", "-1"]):
        code, _, exc = run(args[0], "/nowhere.mcap", *args[1:])
        assert isinstance(exc, ParameterError) and "--max-utterances" in str(exc), args


def test_help_has_an_example() -> None:
    result = CliRunner().invoke(app(), ["table", "--help"])
    assert result.exit_code == 0
    assert "Example" in result.output and "dalog table outcomes" in result.output


def test_a_session_is_grouped_by_the_bounds_of_its_teachers_experiment() -> None:
    """P6 (Experiment 1) and S3 (Experiment 2) with the same number of turns fall in
    different groups: Experiment 1 has no middle group (short below 55)."""
    import polars as pl

    from dalog import analysis as an
    from dalog.tables.kinds import experiment_bounds

    sessions = pl.DataFrame({"file": ["a.mcap", "b.mcap", "c.mcap", "d.mcap"],
                             "teacher": ["P6", "S3", "staged", None]})
    bounds = experiment_bounds({"sessions": sessions})
    assert bounds == {"a.mcap": (55, 100), "b.mcap": (30, 90), "c.mcap": (55, 100)}
    assert experiment_bounds({"sessions": sessions.drop("teacher")}) == {}
    assert an.EXPERIMENT_BOUNDS == {1: (55, 100), 2: (30, 90)}


def test_durations_use_a_files_own_bounds() -> None:
    from pathlib import Path

    from dalog import analysis as an
    from dalog.tables.load import read_tables

    path = Path(__file__).resolve().parents[2] / "recordings" / "patient-stepwise.mcap"
    tabs = read_tables([path])
    (row,) = an.durations(tabs).iter_rows(named=True)
    assert (row["turns"], row["group"]) == (105, "long")
    (row,) = an.durations(tabs, bounds={path.name: (200, 300)}).iter_rows(named=True)
    assert row["group"] == "short"
    (row,) = an.durations(tabs, bounds={path.name: (50, 300)}).iter_rows(named=True)
    assert row["group"] == "middle"
