"""Outputs whole or absent, one rule for missing folders (issue 23, E-H), through real
subprocesses on real file systems: a read-only mount and a full one (tmpfs, as root)."""

from __future__ import annotations

import contextlib
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from read_commands import run

REC = Path(__file__).resolve().parent.parent / "recordings" / "tightening-stepwise.mcap"


@contextlib.contextmanager
def tmpfs(mnt: Path, options: str) -> Iterator[Path]:
    """A tmpfs mounted at ``mnt`` (the tests run as root), unmounted after."""
    mnt.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(mnt)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, f"mount (the tests run as root): {proc.stderr}"
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A 256 KiB tmpfs, filled but for about 16 KiB."""
    with tmpfs(tmp_path / "small", "size=256k") as mnt:
        with (mnt / "filler").open("wb") as f, contextlib.suppress(OSError):
            f.write(b"\0" * (240 << 10))
        yield mnt


@pytest.fixture
def read_only(tmp_path: Path) -> Iterator[Path]:
    """A read-only tmpfs (root ignores permission bits; a read-only mount it does not)."""
    with tmpfs(tmp_path / "ro", "ro,size=64k") as mnt:
        yield mnt


def one_line(proc: subprocess.CompletedProcess[str], *fragments: str) -> None:
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode != 0 and "Traceback" not in proc.stderr, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("dalog: error: "), proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def test_export_into_a_read_only_folder_is_one_line(read_only: Path) -> None:
    """E: it was a traceback from Path.mkdir."""
    one_line(run(["export", str(REC), "-f", "parquet", "-o", str(read_only / "exp")]),
             "Read-only file system")
    assert os.listdir(read_only) == []


def test_export_on_a_full_disk_leaves_no_table_and_no_temporary(small_disk: Path) -> None:
    """G: it left 11 of its 13 tables behind."""
    before = sorted(os.listdir(small_disk))
    one_line(run(["export", str(REC), "-f", "csv", "-o", str(small_disk / "exp")]),
             "no space left")
    assert sorted(os.listdir(small_disk)) == before


def test_export_into_an_existing_folder_on_a_full_disk_leaves_it_as_it_was(
        small_disk: Path, tmp_path: Path) -> None:
    folder = small_disk / "exp"
    folder.mkdir()
    (folder / "mine.txt").write_text("kept")
    one_line(run(["export", str(REC), "-f", "csv", "-o", str(folder), "--force"]),
             "no space left")
    assert os.listdir(folder) == ["mine.txt"] and (folder / "mine.txt").read_text() == "kept"
    assert sorted(os.listdir(small_disk)) == ["exp", "filler"]


def test_sweep_on_a_full_disk_is_one_line(small_disk: Path) -> None:
    """F: it was pyarrow's OSError as a traceback."""
    one_line(run(["sweep", str(REC), "--grid", "alpha=0.05:0.3:40", "-o",
                  str(small_disk / "s.parquet"), "-q", "-j", "1"]), "no space left")
    assert sorted(os.listdir(small_disk)) == ["filler"]


@pytest.mark.parametrize("argv", [
    ["export", str(REC), "-f", "csv", "-o", "{M}/exp"],
    ["sweep", str(REC), "--grid", "alpha=0.1,0.2", "-o", "{M}/s.parquet", "-q", "-j", "1"],
    ["replay", str(REC), "-o", "{M}/r.mcap"],
    ["simulate", "--teacher", "S1", "--turns", "5", "-o", "{M}/sim.mcap"],
    ["simulate", "--teacher", "S1", "--turns", "5", "--runs", "2", "-o", "{M}/sims/"],
    ["view", str(REC), "--save", "{M}/v.rrd", "-q", "-j", "1"],
    ["figure", "fig3", str(REC), "-o", "{M}/fig3"],
    ["table", "outcomes", str(REC), "-f", "csv", "-o", "{M}/t.csv"],
    ["recover", str(REC), "-o", "{M}/rec.mcap"],
], ids=["export", "sweep", "replay", "simulate", "simulate-runs", "view", "figure", "table",
        "recover"])
def test_a_missing_folder_is_the_same_one_line_in_every_command(
        tmp_path: Path, argv: list[str]) -> None:
    """H: one rule: the folder an output goes into must exist; dalog makes no missing
    parent (export -o /nonexistent/dir/ made the whole path)."""
    missing = tmp_path / "no" / "such"
    one_line(run([a.replace("{M}", str(missing)) for a in argv]), "does not exist")
    assert not (tmp_path / "no").exists()


def test_an_output_folder_itself_is_made(tmp_path: Path) -> None:
    """An output that is a folder is made if missing (itself only)."""
    proc = run(["export", str(REC), "-f", "csv", "-o", str(tmp_path / "exp")])
    assert proc.returncode == 0, proc.stderr
    assert len(list((tmp_path / "exp").iterdir())) == 14
    assert [p.name for p in tmp_path.iterdir()] == ["exp"]  # no temporary left
