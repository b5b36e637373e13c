"""SIGINT and SIGTERM to the commands that write a file, with real ``dalog`` processes.

Protects (issue 12.2, 12.4): a signal that lands while a command is writing its output
(the temporary file beside it exists) ends the command like Ctrl-C: exit status 130
(SIGINT) or 143 (SIGTERM), one line on stderr and no traceback, no temporary file left,
and an old output that ``--force`` was replacing left byte for byte as it was. Before the
change SIGTERM killed ``simulate``/``replay`` outright (their ``.part`` file left behind)
and Ctrl-C exited 130 without a word.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

DALOG = [sys.executable, "-m", "dalog"]
ENV = {**os.environ, "CI": "1", "COLUMNS": "200", "PYTHONWARNINGS": "ignore"}
LINE = {signal.SIGINT: "dalog: interrupted\n", signal.SIGTERM: "dalog: terminated\n"}


def _dalog(*args: str, cwd: Path) -> None:
    proc = subprocess.run([*DALOG, *args], capture_output=True, env=ENV, cwd=cwd, timeout=120)
    assert proc.returncode == 0, proc.stderr


def _temporaries(folder: Path, out: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if p.name.startswith(f".{out.name}.")]


def _signal_mid_write(args: list[str], out: Path, sig: signal.Signals) -> tuple[int, str]:
    """Run ``dalog ARGS``; once its temporary output exists, send ``sig``."""
    folder = out.parent
    proc = subprocess.Popen([*DALOG, *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, env=ENV, cwd=folder)
    deadline = time.monotonic() + 60
    while not _temporaries(folder, out):
        assert proc.poll() is None, "the command ended before it wrote its output"
        assert time.monotonic() < deadline, "no temporary output appeared"
        time.sleep(0.005)
    proc.send_signal(sig)  # (writing takes a second or more: the signal lands inside it)
    _, err = proc.communicate(timeout=60)
    return proc.returncode, err.decode()


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("inputs")
    _dalog("simulate", "--turns", "15000", "--seed", "3", "-o", "big.mcap", cwd=folder)
    return folder


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("command", ["simulate", "replay", "sweep"])
def test_a_signal_mid_write_leaves_the_old_output_and_no_temporary_file(
        tmp_path: Path, inputs: Path, command: str, sig: signal.Signals) -> None:
    big = inputs / "big.mcap"
    if command == "sweep":
        out = tmp_path / "S.parquet"
        _dalog("sweep", str(big), "--grid", "alpha=0.1,0.2", "-o", str(out), cwd=tmp_path)
        args = ["sweep", str(big), "--grid", "alpha=0.05:0.3:40", "-o", str(out), "--force"]
    else:
        out = tmp_path / "X.mcap"
        _dalog("simulate", "--turns", "20", "--seed", "1", "-o", str(out), cwd=tmp_path)
        args = (["simulate", "--turns", "20000", "--seed", "2"] if command == "simulate"
                else ["replay", str(big), "--seed", "5"]) + ["-o", str(out), "--force"]
    old = out.read_bytes()
    for _ in range(3):
        code, err = _signal_mid_write(args, out, sig)
        assert "Traceback" not in err
        assert _temporaries(tmp_path, out) == []
        if out.read_bytes() == old:  # it landed inside the write
            assert code == 128 + sig, err
            assert err == LINE[sig]  # one line, no traceback
            return
        # It landed after the rename (a loaded machine can take that long to deliver
        # it): then the new output is complete, and the trial is made again.
        _complete(out)
        out.write_bytes(old)
    pytest.fail("in 3 trials the signal never landed before the output was complete")


def _complete(out: Path) -> None:
    """``out`` is a whole output: a finished recording, or a parquet file that reads."""
    if out.suffix == ".parquet":
        import polars as pl

        assert pl.read_parquet(out).height > 0
        return
    from dalog.mcap import Recording

    assert Recording(str(out)).finished


def test_sigterm_to_recover_keeps_the_old_copy(tmp_path: Path, inputs: Path) -> None:
    """An unfinished recording being recovered over an old copy with --force."""
    big = (inputs / "big.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(big[: len(big) * 2 // 3])
    out = tmp_path / "fixed.mcap"
    out.write_bytes(b"the old copy")
    code, err = _signal_mid_write(["recover", str(cut), "-o", str(out), "--force"], out,
                                  signal.SIGTERM)
    assert code == 143 and err == LINE[signal.SIGTERM]
    assert out.read_bytes() == b"the old copy"
    assert _temporaries(tmp_path, out) == []


@pytest.mark.parametrize("delay", [0.5, 1.5])
def test_sigterm_to_table_o_never_leaves_a_partial_table(
        tmp_path: Path, inputs: Path, delay: float) -> None:
    """Whenever it lands, the old table stays whole (143) or the new one is complete (0).
    (A SIGTERM that lands before Python has even loaded dalog's command line ends the
    process by the default action, -15: nothing had been opened, the old table is whole.)"""
    out = tmp_path / "T.csv"
    out.write_text("old\n")
    proc = subprocess.Popen([*DALOG, "table", "outcomes", str(inputs / "big.mcap"), "-o",
                             str(out), "--force", "--format", "csv"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=ENV)
    time.sleep(delay)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert "Traceback" not in err.decode()
    if proc.returncode == 143:
        assert err.decode() == LINE[signal.SIGTERM] and out.read_text() == "old\n"
    elif proc.returncode == -signal.SIGTERM:
        assert err == b"" and out.read_text() == "old\n"
    else:
        assert proc.returncode == 0, err
        assert "participant" in out.read_text().splitlines()[0]
    assert _temporaries(tmp_path, out) == []


@pytest.mark.parametrize("writer", ["AtomicFile", "RowWriter"])
def test_a_signal_as_the_temporary_file_appears_leaves_no_temporary_file(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, writer: str) -> None:
    """A Ctrl-C that lands just after a writer's temporary file is created (where the
    CI's SIGTERM to `sweep` once landed, leaving `.S.parquet.<hex>.part`) is held until
    whatever removes the file owns it, then raised: no temporary file is left."""
    import pyarrow as pa

    from dalog.replay._sweep_output import RowWriter
    from dalog.run import fsio

    made = fsio._temporary

    def then_interrupted(out: Path) -> tuple[Path, int]:
        got = made(out)
        signal.raise_signal(signal.SIGINT)  # (Python's handler: KeyboardInterrupt)
        return got

    monkeypatch.setattr(fsio, "_temporary", then_interrupted)
    out = tmp_path / "S.parquet"
    with pytest.raises(KeyboardInterrupt):
        if writer == "AtomicFile":
            fsio.AtomicFile(out)
        else:
            RowWriter(out, pa.schema([("x", pa.int64())]))
    assert list(tmp_path.iterdir()) == []
