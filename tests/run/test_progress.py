"""dalog.run.progress: long file lists said in a few words; a progress bar only on a terminal."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pexpect
import pytest

from dalog.run.progress import describe_files, progress, show_progress

from handmade import split_session

ENV = {**os.environ, "CI": "1"}


def test_short_lists_are_named_long_ones_counted() -> None:
    assert describe_files([Path("a.mcap"), Path("b.mcap")]) == "a.mcap, b.mcap"
    many = [Path("sims") / f"s{i}.mcap" for i in range(1000)]
    assert describe_files(many) == "1,000 files in sims/"
    mixed = [Path("x") / "a.mcap", Path("y") / "b.mcap", Path("y") / "c.mcap",
             Path("z") / "d.mcap"]
    assert describe_files(mixed) == "4 files in 3 folders"
    assert describe_files([Path(f"{i}.mcap") for i in range(5)]) == \
        "5 files in the current folder"


def test_bar_is_hidden_off_a_terminal_and_when_quiet(capfd: pytest.CaptureFixture[str]
                                                     ) -> None:
    assert not show_progress(quiet=True)
    with progress(10, "work") as advance:
        for _ in range(10):
            advance(1)
    assert capfd.readouterr().err == ""  # pytest's stderr is not a terminal


@pytest.fixture(scope="module")
def many(tmp_path_factory: pytest.TempPathFactory) -> list[str]:
    from dalog.mcap import write_recording

    folder = tmp_path_factory.mktemp("many")
    first = folder / "s00.mcap"
    write_recording(first, split_session())
    out = [str(first)]
    for i in range(1, 12):
        p = folder / f"s{i:02d}.mcap"
        p.write_bytes(first.read_bytes())
        out.append(str(p))
    return out


def test_view_of_many_files_shows_progress_on_a_terminal_only(many: list[str],
                                                              tmp_path: Path) -> None:
    dalog = [sys.executable, "-m", "dalog", "view"]
    piped = subprocess.run([*dalog, *many, "--save", f"{tmp_path}/piped/"],
                           capture_output=True, text=True, env=ENV, timeout=300)
    assert piped.returncode == 0, piped.stderr
    assert piped.stderr == ""
    assert f"12 files in {Path(many[0]).parent}/" in piped.stdout
    child = pexpect.spawn(dalog[0], [*dalog[1:], *many, "--save", f"{tmp_path}/tty/"],
                          env=ENV, timeout=300, encoding="utf-8", dimensions=(24, 120))
    child.expect("saving")
    child.expect(pexpect.EOF)
    child.close()
    assert child.exitstatus == 0
    quiet = pexpect.spawn(dalog[0], [*dalog[1:], *many, "--save", f"{tmp_path}/q/", "-q"],
                          env=ENV, timeout=300, encoding="utf-8", dimensions=(24, 120))
    quiet.expect(pexpect.EOF)
    quiet.close()
    assert "saving" not in (quiet.before or "")
    assert len(list((tmp_path / "q").iterdir())) == 12
