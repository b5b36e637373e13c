"""Session datasets: dalog export --dataset appends atomically and idempotently; dalog table
--from and dalog.load read them as the recordings themselves."""

from __future__ import annotations

import fcntl
import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import polars as pl
import pytest
from polars.testing import assert_frame_equal

import dalog
from dalog.errors import DatasetError
from dalog.mcap import session_start, write_recording
from dalog.replication.simulate import simulate
from dalog.tables import dataset as ds
from dalog.tables import dataset_chunks
from dalog.tables import export as ex

DALOG = [sys.executable, "-m", "dalog"]
ENV = {**os.environ, "CI": "1", "COLUMNS": "200"}


def simulated(folder: Path, n: int, *, turns: int = 12, seed0: int = 0) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for i in range(seed0, seed0 + n):
        path = folder / f"s{i:03d}.mcap"
        persona = ("staged", "tightening", "no-from-start")[i % 3]
        write_recording(path, simulate(persona, ("stepwise", "switching")[i % 2], seed=i,
                                       turns=turns, participant=f"p{i:03d}"), mode="bulk")
        out.append(path)
    return out


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    # 40 recordings: two chunks, so two workers both have work.
    return simulated(tmp_path_factory.mktemp("rec"), 40, turns=30)


def dalog_cli(*args: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*DALOG, *map(str, args)], capture_output=True, text=True, env=ENV)


def snapshot(root: Path) -> dict[str, str]:
    """Every file of a folder (but the lock) and the hash of its bytes."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and p.name != ".lock"}


def one_error_line(proc: subprocess.CompletedProcess[str], *words: str) -> None:
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dalog: error:"), proc.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


def test_a_dataset_holds_the_tables_of_its_recordings(files: list[Path], tmp_path: Path
                                                      ) -> None:
    root = tmp_path / "ds"
    proc = dalog_cli("export", *files, "--dataset", root)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"{root}: 40 recordings added"
    data = dalog.load(root)
    from_files = dalog.load(files, jobs=1)
    for name in ex.TABLE_NAMES:
        got, want = data[name].collect(), from_files[name].collect()
        assert got.schema == ex.SCHEMAS[name], name
        if name == "sessions":  # the dataset records the absolute path
            got, want = got.drop("path"), want.drop("path")
        assert_frame_equal(got, want, check_row_order=True)
    sessions = data.sessions.collect()
    assert sessions["file"].to_list() == [f.name for f in files]
    assert sessions["sha256"].to_list() == [hashlib.sha256(f.read_bytes()).hexdigest()
                                            for f in files]
    assert sessions["path"].to_list() == [str(f.resolve()) for f in files]
    assert sessions["turns"].to_list() == [30] * 40 and sessions["finished"].all()
    assert sessions["teacher"].to_list() == [session_start(f).metadata["teacher"]
                                             for f in files]
    assert sessions["simulated"].all() and sessions["teacher"].n_unique() == 3


def test_re_exporting_changes_nothing_and_new_files_append(files: list[Path],
                                                           tmp_path: Path) -> None:
    root = tmp_path / "ds"
    ds.append(root, files[:30])
    before = snapshot(root)
    proc = dalog_cli("export", *files[:30], "--dataset", root)
    assert proc.returncode == 0 and "0 recordings added; 30 already there" in proc.stdout
    assert snapshot(root) == before
    s = ds.append(root, files[25:])  # 5 there, 10 new
    assert (len(s.added), len(s.skipped), s.part) == (10, 5, "000002")
    assert dalog.load(root).sessions.collect()["file"].to_list() == [f.name for f in files]
    assert {k: v for k, v in snapshot(root).items() if k in before} == before


def test_a_changed_file_is_refused_and_the_dataset_is_left_as_it_was(files: list[Path],
                                                                     tmp_path: Path) -> None:
    folder = tmp_path / "rec"
    mine = simulated(folder, 3)
    root = tmp_path / "ds"
    ds.append(root, mine)
    before = snapshot(root)
    write_recording(mine[1], simulate("patient", "stepwise", seed=99, turns=5),
                    mode="bulk", overwrite=True)
    proc = dalog_cli("export", *mine, "--dataset", root)
    one_error_line(proc, "s001.mcap", "changed since it was exported")
    other = simulated(tmp_path / "other", 1, seed0=2, turns=7)  # s002.mcap, other content
    one_error_line(dalog_cli("export", *other, "--dataset", root),
                   "another recording named s002.mcap")
    assert snapshot(root) == before


@pytest.mark.parametrize("setup", ["other files", "a file"])
def test_a_folder_that_is_not_a_dataset_is_refused(files: list[Path], tmp_path: Path,
                                                   setup: str) -> None:
    root = tmp_path / "notes"
    if setup == "a file":
        root.write_text("x")
    else:
        root.mkdir()
        (root / "notes.txt").write_text("mine")
    before = root.read_text() if root.is_file() else snapshot(root)
    one_error_line(dalog_cli("export", files[0], "--dataset", root), str(root))
    one_error_line(dalog_cli("table", "utterances", "--from", root), "not a dalog dataset"
                   if setup != "a file" else str(root))
    assert (root.read_text() if root.is_file() else snapshot(root)) == before


def test_a_bad_file_or_a_second_export_writes_nothing(files: list[Path],
                                                      tmp_path: Path) -> None:
    root = tmp_path / "ds"
    ds.append(root, files[:2])
    before = snapshot(root)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + os.urandom(200))
    one_error_line(dalog_cli("export", *files[2:6], bad, "--dataset", root), "bad.mcap")
    assert snapshot(root) == before and not list(root.glob(".incoming-*"))
    with (root / ".lock").open("a") as lock:
        fcntl.flock(lock.fileno(), fcntl.LOCK_EX)
        one_error_line(dalog_cli("export", files[3], "--dataset", root),
                       "another export is writing")
    assert snapshot(root) == before


def test_a_first_export_that_fails_leaves_no_dataset(files: list[Path], tmp_path: Path
                                                     ) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + os.urandom(200))
    new = tmp_path / "new"
    one_error_line(dalog_cli("export", files[0], bad, "--dataset", new), "bad.mcap")
    assert not new.exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    one_error_line(dalog_cli("export", files[0], bad, "--dataset", empty), "bad.mcap")
    assert empty.is_dir() and not any(empty.iterdir())
    one_error_line(dalog_cli("export", tmp_path / "nope.mcap", "--dataset", new), "nope.mcap")
    assert not new.exists()


def test_an_interrupted_export_leaves_the_dataset_as_it_was(tmp_path: Path) -> None:
    many = simulated(tmp_path / "rec", 120, turns=40)
    root = tmp_path / "ds"
    ds.append(root, many[:1])
    before = snapshot(root)
    proc = subprocess.Popen([*DALOG, "export", *map(str, many), "--dataset", str(root),
                             "--jobs", "1"], env=ENV, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while not any((p / "q_snapshot").is_dir() and any((p / "q_snapshot").iterdir())
                  for p in root.glob(".incoming-*")):  # the first chunk is written
        assert proc.poll() is None and time.monotonic() < deadline, "export ended first"
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert list(root.glob(".incoming-*"))  # killed mid-export: its part is not committed
    assert {k: v for k, v in snapshot(root).items() if not k.startswith(".incoming")} == \
        before
    assert dalog.load(root).sessions.collect().height == 1
    s = ds.append(root, many)  # the next export cleans up and completes
    assert len(s.added) == 119 and not list(root.glob(".incoming-*"))
    assert dalog.load(root).sessions.collect().height == 120


def test_the_dataset_is_the_same_on_one_or_two_cores(files: list[Path],
                                                     tmp_path: Path) -> None:
    roots = []
    for jobs in (1, 2):
        root = tmp_path / f"ds{jobs}"
        proc = dalog_cli("export", *files, "--dataset", root, "--jobs", jobs)
        assert proc.returncode == 0, proc.stderr
        roots.append(snapshot(root))
    assert roots[0] == roots[1]
    assert len([k for k in roots[0] if k.endswith(".parquet")]) == 2 * len(ds.STORED)


@pytest.mark.parametrize("what", ["utterances", "outcomes", "curves", "tightening",
                                  "stages"])
def test_table_from_a_dataset_is_the_table_of_its_files(files: list[Path], tmp_path: Path,
                                                        what: str) -> None:
    root = tmp_path / "ds"
    ds.append(root, files)
    outs = [dalog_cli("table", what, *files, "-f", "csv", "--jobs", "1"),
            dalog_cli("table", what, *files, "-f", "csv", "--jobs", "2"),
            dalog_cli("table", what, "--from", root, "-f", "csv")]
    for proc in outs:
        assert proc.returncode == 0, proc.stderr
    assert outs[0].stdout == outs[1].stdout == outs[2].stdout
    assert pl.read_csv(outs[0].stdout.encode()).height > 0


def test_open_dataset_names_the_problem(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="no such dataset folder"):
        ds.open_dataset(tmp_path / "nowhere")
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / ds.MARKER).write_text('{"format": "dalog-dataset", "version": 99}')
    with pytest.raises(DatasetError, match="version 99"):
        ds.open_dataset(tmp_path / "old")


@pytest.mark.parametrize("what", ["utterances", "outcomes", "curves", "tightening",
                                  "stages"])
def test_tables_batch_by_batch_are_the_tables_of_all_sessions(
        files: list[Path], tmp_path: Path, what: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # Two chunks in two batches of 32 sessions: the table of every batch, concatenated, is
    # the table of all the sessions at once (curves: in session order).
    from dalog import analysis as an
    from dalog.tables import kinds as tables_of

    root = tmp_path / "ds"
    ds.append(root, files)
    monkeypatch.setattr(tables_of, "BATCH", {})
    monkeypatch.setattr(tables_of, "DEFAULT_BATCH", ds.CHUNK_FILES)
    data = ds.open_dataset(root)
    assert len(list(data.batches(ds.CHUNK_FILES))) == 2
    w = tables_of.What(what)
    got = tables_of.compute(w, tables_of.Context(data, w))
    got = got if isinstance(got, pl.DataFrame) else pl.concat(list(got))
    full = data.tables()
    if what == "utterances":
        bounds = tables_of.experiment_bounds(full)
        want = an.utterance_table(full).join(
            an.durations(full, bounds=bounds).select("file", "group"), on="file", how="left")
    elif what == "curves":
        order = {f.name: i for i, f in enumerate(files)}
        want = an.curves(full).sort(pl.col("file").replace_strict(order), "block", "state",
                                    "action", maintain_order=True)
    else:
        want = {"outcomes": an.outcome_table, "tightening": an.tightening,
                "stages": an.stages}[what](full)
    assert_frame_equal(got, want)
    assert got.height > 0


def test_a_recording_is_read_a_bounded_number_of_events_at_a_time(
        files: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Protects bounded memory on one long recording (issue 11.2): the builder spills its
    # rows every SPILL_EVENTS events into one parquet row group per spill, and the tables
    # are the same as those built whole (rows, order, sessions row: turns, events, end).
    whole = ds.read_frames(files[:3])
    monkeypatch.setattr(ex, "SPILL_EVENTS", 7)
    monkeypatch.setattr(ex.TableBuilder.__init__, "__kwdefaults__", {"every": 7})
    monkeypatch.setattr(dataset_chunks, "ROW_GROUP_BYTES", 1)  # a group per non-empty spill
    data = ds.read(files[:3], tmp_path / "scratch")
    for name, df in whole.items():
        assert_frame_equal(data.scan(name).collect(), df, check_exact=True), name
    import pyarrow.parquet as pq
    (reward,) = data.files("reward")
    assert pq.ParquetFile(reward).num_row_groups > 10
    sessions = data.scan("sessions").collect()
    assert sessions["turns"].to_list() == whole["sessions"]["turns"].to_list()
    assert sessions["turns"].min() > 0 and sessions["events"].min() > 7
