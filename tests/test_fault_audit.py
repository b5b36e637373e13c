"""Failures of issue 12 that had no CLI test of their own, through real subprocesses:
metadata nested 5,000 deep refused by every read command (not only ``info``); a missing
output folder is one line in every command that writes one file (the one rule for every
command, folders too: tests/test_outputs.py; replicate and fit:
tests/replication/test_replicate.py);
``--force`` never writes onto an input reached through a hard link (``table``,
``replay``, not only ``sweep``)."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import violations
from test_mcap_hostile import _deep, _head, _message, _schema_channel, _tail
from test_protocol_reads import COMMANDS, _argv, _run

from dalog import events as ev
from dalog.mcap import limits


def _one_line(stderr: str, returncode: int, *fragments: str) -> None:
    lines = stderr.strip().splitlines()
    assert returncode != 0 and "Traceback" not in stderr, stderr
    assert len(lines) == 1 and lines[0].startswith("dalog: error: "), stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def test_metadata_nested_5000_deep_is_one_line_in_every_read_command(tmp_path: Path) -> None:
    path = tmp_path / "deep.mcap"
    path.write_bytes(_head() + _schema_channel(ev.SessionStart) + _message(_deep(5_000))
                     + _tail())

    def one(command: str) -> tuple[str, str, int]:
        out = tmp_path / command
        out.mkdir()
        proc = _run(_argv(command, path, out))
        return command, proc.stderr or f"(no stderr; stdout {proc.stdout!r})", proc.returncode

    with ThreadPoolExecutor(3) as pool:
        for _command, stderr, code in pool.map(one, COMMANDS):
            _one_line(stderr, code, str(path), "nested", f"limit {limits.MAX_JSON_DEPTH}")


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return violations.write(tmp_path_factory.mktemp("rec") / "a.mcap", violations.base())


WRITERS = {
    "replay": lambda src, out: ["replay", src, "-o", out + ".mcap"],
    "simulate": lambda src, out: ["simulate", "--teacher", "S1", "--turns", "5", "-o",
                                  out + ".mcap"],
    "sweep": lambda src, out: ["sweep", src, "--grid", "alpha=0.1,0.2", "-o", out + ".csv",
                               "-q", "-j", "1"],
    "table": lambda src, out: ["table", "outcomes", src, "-f", "csv", "-o", out + ".csv"],
    "recover": lambda src, out: ["recover", src, "-o", out + ".mcap"],
}


def test_a_missing_output_folder_is_one_line_in_every_writing_command(
        recording: Path, tmp_path: Path) -> None:
    missing = tmp_path / "no" / "such"

    def one(name: str) -> tuple[str, str, int]:
        proc = _run(WRITERS[name](str(recording), str(missing / "out")))
        return name, proc.stderr or f"{name}: no stderr; stdout {proc.stdout!r}", proc.returncode

    with ThreadPoolExecutor(3) as pool:
        for _name, stderr, code in pool.map(one, WRITERS):
            _one_line(stderr, code, "does not exist")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("argv", [
    lambda src, link: ["table", "outcomes", src, "-f", "csv", "-o", link, "--force"],
    lambda src, link: ["replay", src, "-o", link, "--force"],
], ids=["table", "replay"])
def test_force_never_writes_onto_an_input_through_a_hard_link(
        recording: Path, tmp_path: Path, argv: object) -> None:
    src = tmp_path / "in.mcap"
    src.write_bytes(recording.read_bytes())
    link = tmp_path / "link.mcap"
    os.link(src, link)
    before = src.read_bytes()
    proc = _run(argv(str(src), str(link)))  # type: ignore[operator]
    _one_line(proc.stderr, proc.returncode)
    assert src.read_bytes() == before == link.read_bytes()
