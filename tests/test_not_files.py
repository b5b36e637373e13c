"""Only regular files are recordings: a path that is a device (a symlink to /dev/zero), a
pipe or a directory is refused by every read command at once, in one line, before a byte
is read (issue 23, A: `table` and `export` read /dev/zero without end)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from read_commands import READ_COMMANDS, run_read


@pytest.fixture(scope="module")
def not_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("notfiles")
    zero = folder / "zero.mcap"
    zero.symlink_to("/dev/zero")
    fifo = folder / "fifo.mcap"
    os.mkfifo(fifo)
    directory = folder / "dir.mcap"
    directory.mkdir()
    return {"a character device": zero, "a pipe": fifo, "a directory": directory}


@pytest.mark.parametrize("command", sorted(READ_COMMANDS))
def test_every_read_command_refuses_what_is_not_a_regular_file(
        command: str, not_files: dict[str, Path], tmp_path: Path) -> None:
    for kind, path in not_files.items():
        proc = run_read(command, path, tmp_path / kind.replace(" ", "-"), timeout=60)
        assert proc.returncode == 2, (kind, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and f"is {kind}" in lines[0], (kind, proc.stderr)
        assert "Traceback" not in proc.stderr


def test_a_symlink_to_a_regular_recording_is_read(tmp_path: Path) -> None:
    rec = Path(__file__).parent.parent / "recordings" / "tightening-stepwise.mcap"
    link = tmp_path / "link.mcap"
    link.symlink_to(rec)
    assert run_read("verify", link, tmp_path / "out").returncode == 0


def test_a_file_growing_while_read_is_read_as_it_was_at_open(tmp_path: Path) -> None:
    """Bytes appended after the open are not read (the read is bounded by the size)."""
    from dalog.errors import FileFormatError
    from dalog.run.inputs import open_regular

    f = tmp_path / "growing"
    f.write_bytes(b"x" * 1000)
    with open_regular(f, FileFormatError) as stream:
        with f.open("ab") as more:
            more.write(b"y" * 5000)
        assert stream.read() == b"x" * 1000
        assert stream.seek(0, os.SEEK_END) == 1000
