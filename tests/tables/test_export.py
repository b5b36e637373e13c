"""dalog export: one table per event kind with a fixed schema, concatenable across sessions."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import msgspec
import polars as pl
import pytest

from dalog import events as ev
from dalog.errors import OutputExistsError
from dalog.mcap import read_events, read_messages
from dalog.tables import export as ex
from dalog.tables.dataset import EXPORTED, export_folder

from sessions import record_session

DALOG = [sys.executable, "-m", "dalog"]
ENV = {**os.environ, "CI": "1", "COLUMNS": "200"}
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def known(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("exp")
    return (record_session(d / "a.mcap", turns=40, seed=2),
            record_session(d / "b.mcap", learner="switching", turns=25, seed=3))


def _tables(path: Path) -> dict[str, pl.DataFrame]:
    return ex.tables(((m.event, m.log_time_ns) for m in read_messages(path)), file=path.name)


def _counts(path: Path) -> dict[str, int]:
    out: dict[str, int] = {}
    for e in read_events(path):
        k = ev.kind_of(type(e))
        out[k] = out.get(k, 0) + 1
    return out


def test_one_table_per_kind_with_a_row_per_event(known: tuple[Path, Path]) -> None:
    a, _ = known
    tabs = _tables(a)
    assert set(tabs) == set(ex.TABLE_NAMES)
    counts = _counts(a)
    for kind in ex.EVENT_KINDS:
        assert tabs[kind].height == counts.get(kind, 0), kind
    assert counts["reward"] == 40 and counts["perception"] == 40
    # the tidy q table: one row per snapshot, state and action
    q = [e for e in read_events(a) if isinstance(e, ev.QSnapshot)]
    assert tabs["q_values"].height == sum(len(acts) for s in q for acts in s.states.values())
    assert tabs["sessions"].row(0, named=True) | {"start_time": None, "end_time": None} == {
        **dict.fromkeys(ex.SESSIONS), "file": "a.mcap", "participant": "T2",
        "learner": "stepwise", "finished": None, "seed": 2, "rng": "dalog.rng.v2",
        "experiment": "", "operator": "", "world": "fruits-ja", "dalog_version":
        tabs["session_start"]["dalog_version"][0], "schema_version": 2,
        "params": tabs["session_start"]["params"][0], "simulated": False, "teacher": None,
        "end_reason": "completed", "turns": 40, "events": sum(counts.values())}


def test_every_table_has_its_fixed_schema_whatever_the_learner(known: tuple[Path, Path]
                                                               ) -> None:
    # A stepwise and a switching session (other blocks, splits, policy changes): the same
    # typed columns, none of dtype Null, even for kinds a session has no events of.
    for path in known:
        for name, df in _tables(path).items():
            assert df.schema == ex.SCHEMAS[name], (path.name, name)
            assert not any(isinstance(t, pl.Null) for t in df.schema.values())
    both = ex.concat_tables([_tables(p) for p in known])
    assert both["reward"].height == 40 + 25
    assert both["decision"].schema["log_time"] == pl.Datetime("ns", "UTC")


def test_the_schema_covers_every_field_of_every_event() -> None:
    # Adding a field to an event without a column for it fails here.
    nested = {"world": "world.", "blocks": "blocks", "states": "states"}
    for cls in ev.EVENT_TYPES:
        cols = ex.SCHEMAS[ev.kind_of(cls)].names()
        for field in cls.__struct_fields__:
            want = nested.get(field, field)
            assert any(c == want or c.startswith(want) for c in cols), (cls.__name__, field)


def test_values_survive_the_flattening(known: tuple[Path, Path]) -> None:
    a, _ = known
    tabs = _tables(a)
    events = [m for m in read_messages(a)]
    first = next(m for m in events if isinstance(m.event, ev.Decision))
    d = tabs["decision"].row(0, named=True)
    assert d["log_time"].timestamp() * 1e9 == pytest.approx(first.log_time_ns, abs=1e3)
    dec = first.event
    assert isinstance(dec, ev.Decision)
    assert {b["block"]: (b["state"], b["action"], b["draw"],
                         {p["action"]: p["p"] for p in b["probabilities"]})
            for b in d["blocks"]} == {
        k: (c.state, c.action, c.draw, c.probabilities) for k, c in dec.blocks.items()}
    snap = next(m.event for m in events if isinstance(m.event, ev.QSnapshot))
    assert isinstance(snap, ev.QSnapshot)
    row = tabs["q_snapshot"].row(0, named=True)
    assert {(s["state"], s["action"]): (s["q"], s["p"]) for s in row["states"]} == {
        (st, a): (av.q, av.p) for st, acts in snap.states.items() for a, av in acts.items()}
    start = next(m.event for m in events if isinstance(m.event, ev.SessionStart))
    assert isinstance(start, ev.SessionStart)
    s = tabs["session_start"].row(0, named=True)
    assert json.loads(s["params"]) == msgspec.to_builtins(start.params)
    assert s["world.particles"] == list(start.world.particles)


def test_docs_list_the_schema_as_the_code_defines_it() -> None:
    text = (ROOT / "docs" / "DATA.md").read_text()
    assert ex.schema_markdown() in text, (
        "docs/DATA.md is out of date: paste dalog.tables.export.schema_markdown() into it")


@pytest.mark.parametrize("fmt", ["parquet", "csv", "ndjson"])
def test_export_writes_every_table_in_each_format(known: tuple[Path, Path], tmp_path: Path,
                                                  fmt: str) -> None:
    out = tmp_path / "t"
    proc = subprocess.run([*DALOG, "export", *map(str, known), "--format", fmt, "-o", str(out)],
                          capture_output=True, text=True, env=ENV)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"{out}: {len(EXPORTED)} tables ({fmt}) of " \
        f"{known[0]}, {known[1]}"
    read = {"parquet": pl.read_parquet, "csv": pl.read_csv, "ndjson": pl.read_ndjson}[fmt]
    df = read(out / f"reward.{fmt}")
    assert df.height == 65 and {"file", "participant", "value", "turn"} <= set(df.columns)
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{n}.{fmt}" for n in EXPORTED)
    # (no side streams in these files; an empty ndjson file is empty, which polars can't read)
    if fmt == "ndjson":
        assert (out / "media.ndjson").stat().st_size == 0
    else:
        assert read(out / f"media.{fmt}").height == 0
    dec = read(out / f"decision.{fmt}")
    assert dec.columns == ex.SCHEMAS["decision"].names()
    if fmt == "csv":  # lists of structs as JSON, lists of names joined by |
        assert json.loads(dec["blocks"][0])[0]["probabilities"][0]["action"]
        assert read(out / "session_start.csv")["world.particles"][0] == "yo|ne|ka"
    if fmt == "parquet":
        assert pl.read_parquet(out / "decision.parquet").schema == ex.SCHEMAS["decision"]


def test_export_refuses_to_overwrite_and_writes_nothing_on_a_bad_file(
        known: tuple[Path, Path], tmp_path: Path) -> None:
    out = tmp_path / "t"
    export_folder(list(known), out, "parquet")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(OutputExistsError):
        export_folder(list(known), out, "parquet")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    fresh = tmp_path / "fresh"
    proc = subprocess.run([*DALOG, "export", str(known[0]), str(bad), "-o", str(fresh)],
                          capture_output=True, text=True, env=ENV)
    assert proc.returncode != 0 and "bad.mcap" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not fresh.exists()


def test_export_on_two_cores_writes_the_same_bytes(tmp_path: Path) -> None:
    from dalog.mcap import write_recording
    from dalog.replication.simulate import simulate

    files = []
    for i in range(40):  # two chunks: the second worker has work
        path = tmp_path / f"s{i:02d}.mcap"
        write_recording(path, simulate("staged", ("stepwise", "switching")[i % 2], seed=i,
                                       turns=12, participant=f"p{i}"), mode="bulk")
        files.append(str(path))
    outs = []
    for jobs in ("1", "2"):
        out = tmp_path / f"out{jobs}"
        proc = subprocess.run([*DALOG, "export", *files, "-o", str(out), "--jobs", jobs],
                              capture_output=True, text=True, env=ENV)
        assert proc.returncode == 0, proc.stderr
        outs.append({p.name: p.read_bytes() for p in sorted(out.iterdir())})
    assert outs[0] == outs[1]
    assert pl.read_parquet(tmp_path / "out2" / "sessions.parquet")["file"].to_list() == \
        [Path(f).name for f in files]


def test_parquet_of_many_small_parts_has_few_row_groups(tmp_path: Path) -> None:
    """write_parts gathers small parts into row groups of about ROW_GROUP_BYTES: a
    parquet writer keeps every group's metadata until it closes, so a group per part
    grew the memory of a million-turn export by 430 MB. Rows and order are kept."""
    import pyarrow.parquet as pq

    from dalog.tables import files as tf

    parts = [pl.DataFrame({"i": list(range(k * 100, k * 100 + 100)), "s": ["x" * 50] * 100})
             for k in range(2000)]
    size = sum(p.to_arrow().nbytes for p in parts)
    out = tmp_path / "t.parquet"
    tf.write_parts(iter(parts), out, "parquet")
    meta = pq.ParquetFile(out).metadata
    assert meta.num_rows == 200_000
    assert meta.num_row_groups <= -(-size // tf.ROW_GROUP_BYTES) + 1 < len(parts)
    assert pl.read_parquet(out)["i"].to_list() == list(range(200_000))
    empty = tmp_path / "e.parquet"
    tf.write_parts(iter([pl.DataFrame({"i": []}, schema={"i": pl.Int64})]), empty, "parquet")
    assert pl.read_parquet(empty).schema == pl.Schema({"i": pl.Int64})
