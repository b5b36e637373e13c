"""dalog export: one polars table per event kind, flattened, concatenable across sessions."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import polars as pl
import pytest

from dalog import events as ev
from dalog.errors import OutputExistsError
from dalog.export import concat_tables, tables
from dalog.mcap import read_events, read_messages
from dalog.recording import export_files

from sessions import record_session

DALOG = [sys.executable, "-m", "dalog"]
ENV = {**os.environ, "CI": "1", "COLUMNS": "200"}


@pytest.fixture(scope="module")
def known(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("exp")
    return (record_session(d / "a.mcap", turns=40, seed=2),
            record_session(d / "b.mcap", learner="switching", turns=25, seed=3))


def _counts(path: Path) -> dict[str, int]:
    out: dict[str, int] = {}
    for e in read_events(path):
        k = ev.kind_of(type(e))
        out[k] = out.get(k, 0) + 1
    return out


def test_one_table_per_kind_with_a_row_per_event(known: tuple[Path, Path]) -> None:
    a, _ = known
    tabs = tables(((m.event, m.log_time_ns) for m in read_messages(a)), file=a.name)
    counts = _counts(a)
    for kind, n in counts.items():
        assert tabs[kind].height == n, kind
    assert counts["reward"] == 40 and counts["perception"] == 40
    # the tidy q table: one row per snapshot, state and action
    q = [e for e in read_events(a) if isinstance(e, ev.QSnapshot)]
    assert tabs["q_values"].height == sum(len(acts) for s in q for acts in s.states.values())


def test_nested_fields_become_dotted_columns(known: tuple[Path, Path]) -> None:
    a, _ = known
    tabs = tables(((m.event, m.log_time_ns) for m in read_messages(a)), file=a.name)
    dec = tabs["decision"]
    for col in ("file", "participant", "learner", "seq", "turn", "log_time_ns", "motion",
                "blocks.motion.probabilities.nod", "blocks.memory.action",
                "blocks.speech.draw", "belief"):
        assert col in dec.columns, col
    assert dec["participant"].unique().to_list() == ["T2"]
    first = next(e for e in read_events(a) if isinstance(e, ev.Decision))
    assert dec["blocks.motion.probabilities.nod"][0] == first.blocks["motion"].probabilities["nod"]
    assert "states.ka.nod.p" in tabs["q_snapshot"].columns
    assert set(tabs["q_values"].columns) >= {"block", "state", "action", "q", "p", "turn"}


def test_sessions_of_both_learners_concatenate(known: tuple[Path, Path]) -> None:
    per_file = [tables(((m.event, m.log_time_ns) for m in read_messages(f)), file=f.name)
                for f in known]
    both = concat_tables(per_file)
    assert both["reward"].height == 40 + 25
    assert sorted(both["reward"]["file"].unique().to_list()) == ["a.mcap", "b.mcap"]
    dec = both["decision"]
    # switching has a process block, stepwise a memory block: nulls elsewhere
    sw = dec.filter(pl.col("learner") == "switching")
    n_decisions = sum(isinstance(e, ev.Decision) for e in read_events(known[1]))
    assert sw.height == n_decisions == 26  # 25 turns, one corrected
    assert sw["blocks.memory.action"].null_count() == n_decisions
    assert "blocks.process.action" in dec.columns


@pytest.mark.parametrize("fmt", ["parquet", "csv", "ndjson"])
def test_export_writes_every_table_in_each_format(known: tuple[Path, Path], tmp_path: Path,
                                                  fmt: str) -> None:
    out = tmp_path / "t"
    proc = subprocess.run([*DALOG, "export", *map(str, known), "--format", fmt, "-o", str(out)],
                          capture_output=True, text=True, env=ENV)
    assert proc.returncode == 0, proc.stderr
    reward = out / f"reward.{fmt}"
    df = {"parquet": pl.read_parquet, "csv": pl.read_csv, "ndjson": pl.read_ndjson}[fmt](reward)
    assert df.height == 65 and {"file", "participant", "value", "turn"} <= set(df.columns)
    assert (out / f"q_values.{fmt}").exists() and (out / f"session_start.{fmt}").exists()


def test_export_refuses_to_overwrite_and_writes_nothing_on_a_bad_file(
        known: tuple[Path, Path], tmp_path: Path) -> None:
    out = tmp_path / "t"
    export_files(known, out, "parquet")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(OutputExistsError):
        export_files(known, out, "parquet")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    fresh = tmp_path / "fresh"
    proc = subprocess.run([*DALOG, "export", str(known[0]), str(bad), "-o", str(fresh)],
                          capture_output=True, text=True, env=ENV)
    assert proc.returncode != 0 and "bad.mcap" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not fresh.exists()
