"""Benchmark of dalog's MCAP layer against mcap's own reader and writer doing the same job.

The question it answers (issue 11): should dalog's record layer and writer be mcap's own
(``mcap.stream_reader.StreamReader``, ``mcap.writer.Writer``) or dalog's? Each row runs
the same job three ways in one process, alternately (so all see the same machine load):

* **raw mcap**: mcap on pre-encoded bytes, no dalog types (the floor of mcap's own cost:
  ``make_reader(f).iter_messages(log_time_order=False)`` without decoding; ``Writer``
  ``add_message`` of encoded messages). BENCHMARKS.md's earlier ratios are against it;
* **mcap doing dalog's job**: mcap's StreamReader (CRCs checked) with dalog's decoders
  per channel; mcap's Writer (``enable_data_crcs``, zstd, every index) fed by dalog's
  encoder and validator, ``flush()`` after each group for a live file;
* **dalog**: ``read_events``; ``RecordingWriter.write`` (bulk) / ``write_group`` (live);
* **dalog before**: the same calls on ``dalog/mcap_io.py`` as it was at ``--before REV``
  (default b04f568, the last commit that had it; loaded with ``git show``: no column
  without git), which read the whole file into memory and wrote live files unchunked.

Files: a stepwise-like session of 200,000 events (per turn: perception, utterance,
decision, reward and three Q snapshots); written bulk (1 MiB zstd chunks), live (one zstd
chunk per group) and as an old unchunked live file (dalog 0.1's layout). Workloads:
``dalog table``'s per-file work (read, ``export.tables``, the outcomes table) and
``dalog sweep``'s (read, ``compile_recording``, 100 parameter sets) on a simulated
20,000-turn session, with each reader.

Reads are timed in CPU time of the process (single-threaded, so less sensitive to other
load on a shared machine than wall time), writes in wall time (the bulk writer compresses
on a second thread).

Run: ``.venv/bin/python benchmarks/bench_io.py [--events N] [--repeat R] [--quick]
[--before REV]``
(``--quick``: 50,000 events, 4,000 turns, best of 3). Prints a markdown table.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer

from dalog import events as ev
from dalog.events import codec
from dalog.mcap import BULK_CHUNK_SIZE, LIBRARY, PROFILE, RecordingWriter, read_events
from dalog.mcap.decode import fast_decoder
from dalog.mcap.validate import fast_validator

OBJECTS = ("apple", "banana")
WORDS = ("apple", "banana", "tasty")
PARTICLES = ("yo", "ne", "ka")
MOTIONS = ("nod", "shake", "tilt")
SPEECH = ("yes", "no", "silence")
Timed = tuple[ev.Event, int]


def make_events(n: int) -> list[Timed]:
    """A stepwise-learner-like session of about ``n`` events with their log times (ns)."""
    world = ev.World(name="paper", objects=OBJECTS, words=WORDS, particles=PARTICLES,
                     true_pairs=tuple(ev.Pair(o, w) for o in OBJECTS for w in (o, "tasty")))
    out: list[Timed] = []
    seq = 0
    t = 1_700_000_000_000_000_000

    def add(event: ev.Event) -> None:
        nonlocal seq
        out.append((event, t))
        seq += 1

    add(ev.SessionStart(rng="dalog.rng.v2", seq=seq, turn=0, learner="stepwise",
                        params={"alpha": 0.1, "temperature": 0.5, "split": True, "n": 3},
                        seed=42, world=world, participant="p07", dalog_version="0.1.0",
                        experiment="bench", operator="op"))
    turn = 0
    while len(out) < n - 1:
        turn += 1
        obj, word, particle = OBJECTS[turn % 2], WORDS[turn % 3], PARTICLES[turn % 3]
        t += 1_000_000
        add(ev.Perception(seq=seq, turn=turn, object=obj, source="camera", confidence=0.93))
        t += 2_500_000_000
        add(ev.Utterance(seq=seq, turn=turn, text=f"{word} {particle}", word=word,
                         particle=particle, label="yes" if word in (obj, "tasty") else "no"))
        blocks = {
            "memory": ev.BlockChoice(state=f"{obj}_{word}", action="yes",
                                     probabilities={"yes": 0.62, "no": 0.38},
                                     draw=(turn * 0.618) % 1.0),
            "motion": ev.BlockChoice(state=f"{particle}_yes", action="nod",
                                     probabilities={m: 1 / 3 for m in MOTIONS},
                                     draw=(turn * 0.414) % 1.0),
            "speech": ev.BlockChoice(state=f"{particle}_yes", action="yes",
                                     probabilities={s: 1 / 3 for s in SPEECH},
                                     draw=(turn * 0.732) % 1.0),
        }
        add(ev.Decision(seq=seq, turn=turn, object=obj, word=word, particle=particle,
                        blocks=blocks, motion="nod", speech="yes", belief="yes"))
        t += 1_500_000_000
        add(ev.Reward(seq=seq, turn=turn, value=1 if turn % 3 else -1, judged_turn=turn,
                      latency_s=1.25))
        for block, actions, states in (
            ("memory", ("yes", "no"), [f"{o}_{w}" for o in OBJECTS for w in WORDS]),
            ("motion", MOTIONS, [f"{p}{b}" for p in PARTICLES for b in ("", "_yes", "_no")]),
            ("speech", SPEECH, [f"{p}{b}" for p in PARTICLES for b in ("", "_yes", "_no")]),
        ):
            table = {s: {a: ev.ActionValue(q=0.01 * turn + i, p=1 / len(actions))
                         for i, a in enumerate(actions)} for s in states}
            add(ev.QSnapshot(seq=seq, turn=turn, block=block, states=table))
    add(ev.SessionEnd(seq=seq, turn=turn, reason="completed", turns=turn))
    return out


def groups_of(events: list[Timed]) -> list[list[Timed]]:
    """Each input with the events derived from it (what a live session writes at once)."""
    out: list[list[Timed]] = []
    for e, t in events:
        if ev.is_input(e) or not out:
            out.append([(e, t)])
        else:
            out[-1].append((e, t))
    return out


# ------------------------------------------------------------------ mcap doing dalog's job


def mcap_read_events(path: Path) -> Iterator[ev.Event]:
    """dalog's typed events through mcap's StreamReader (CRCs checked) and dalog's
    validating decoders, one per channel: mcap as dalog's record layer."""
    schemas: dict[int, str] = {}
    decoders: dict[int, Callable[[bytes], ev.Event]] = {}
    with open(path, "rb") as f:
        for record in StreamReader(f, validate_crcs=True).records:
            kind = type(record).__name__
            if kind == "Message":
                yield decoders[record.channel_id](record.data)  # type: ignore[attr-defined]
            elif kind == "Schema":
                schemas[record.id] = record.name  # type: ignore[attr-defined]
            elif kind == "Channel":
                cls = codec.TYPES_BY_SCHEMA[schemas[record.schema_id]]  # type: ignore[attr-defined]
                decoders[record.id] = fast_decoder(cls)  # type: ignore[attr-defined]


def mcap_write(path: Path, grouped: list[list[Timed]], live: bool) -> None:
    """dalog's events through dalog's encoder and validator into mcap's Writer: mcap as
    dalog's writer (a live file: ``flush()``, which ends the chunk, after each group)."""
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=2**40 if live else BULK_CHUNK_SIZE,
                   compression=CompressionType.ZSTD, index_types=IndexType.ALL,
                   enable_data_crcs=True)
        w.start(PROFILE, LIBRARY)
        channels: dict[type[ev.Event], int] = {}
        for group in grouped:
            for event, t in group:
                cls = type(event)
                ch = channels.get(cls)
                if ch is None:
                    sid = w.register_schema(ev.schema_name(cls), "jsonschema",
                                            codec.schema_bytes(cls))
                    ch = channels[cls] = w.register_channel(ev.TOPICS[cls], "json", sid)
                data = codec.encode(event)
                fast_validator(cls)(data)
                w.add_message(ch, t, data, t, event.seq & 0xFFFFFFFF)
            if live:
                w.flush()  # type: ignore[no-untyped-call]
        w.finish()  # type: ignore[no-untyped-call]


def raw_write(path: Path, encoded: list[tuple[type[ev.Event], bytes, int]],
              chunked: bool) -> None:
    """Pre-encoded messages into mcap's Writer (the floor of mcap's cost)."""
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=BULK_CHUNK_SIZE, use_chunking=chunked,
                   compression=CompressionType.ZSTD if chunked else CompressionType.NONE,
                   index_types=IndexType.ALL)
        w.start(PROFILE, "raw")
        channels: dict[type[ev.Event], int] = {}
        for cls, data, t in encoded:
            ch = channels.get(cls)
            if ch is None:
                sid = w.register_schema(ev.schema_name(cls), "jsonschema",
                                        codec.schema_bytes(cls))
                ch = channels[cls] = w.register_channel(ev.TOPICS[cls], "json", sid)
            w.add_message(ch, t, data, t, 0)
            if not chunked:
                w.flush()  # type: ignore[no-untyped-call]
        w.finish()  # type: ignore[no-untyped-call]


def raw_read(path: Path) -> int:
    with open(path, "rb") as f:
        return sum(1 for _ in make_reader(f).iter_messages(log_time_order=False))


def dalog_write(path: Path, grouped: list[list[Timed]], live: bool) -> None:
    with RecordingWriter(path, mode="durable" if live else "bulk", overwrite=True) as w:
        if live:
            for group in grouped:
                w.write_group(group)
        else:
            for group in grouped:
                for event, t in group:
                    w.write(event, t)


def count(events: Iterator[ev.Event]) -> int:
    return sum(1 for _ in events)


# ------------------------------------------------------------------ workloads


def table_work(events: Iterator[ev.Event], path: Path) -> int:
    """``dalog table``'s per-file work: the export tables, then the outcomes table."""
    from dalog.tables import What, export
    from dalog.tables.kinds import compute

    with_times = ((e, 0) for e in events)
    return compute(What.outcomes, export.tables(with_times, file=path.name)).height


def sweep_work(events: Iterator[ev.Event], path: Path) -> int:
    """``dalog sweep``'s per-file work: compile the recording, run 100 parameter sets."""
    from dalog.learners.batch import compile_recording, run
    from dalog.replay.sweep import grid_block

    program = compile_recording(events)
    grid = {"alpha": [0.05 * i for i in range(1, 11)], "tau": [0.1 * i for i in range(1, 11)]}
    params = grid_block(program.learner, program.params, grid, {}, 0, 100)
    run(program, params, threshold=0.9, decisions=False)
    return params.size


def before_module(rev: str, folder: Path) -> ModuleType | None:
    """dalog's MCAP module as it was at ``rev`` (None: no git, or no such file there)."""
    root = Path(__file__).resolve().parent.parent
    try:
        source = subprocess.run(["git", "show", f"{rev}:dalog/mcap_io.py"], cwd=root,
                                capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    path = folder / "dalog_mcap_io_before.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("dalog_mcap_io_before", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def before_write(old: Any, path: Path, grouped: list[list[Timed]], live: bool) -> None:
    with old.RecordingWriter(path, mode="durable" if live else "bulk", overwrite=True) as w:
        for group in grouped:
            for event, t in group:
                w.write(event, t)


def best(fns: list[Callable[[], object]], repeat: int, cpu: bool = False) -> list[float]:
    """Best time of each function, run alternately so that all see the same load."""
    clock = time.process_time if cpu else time.perf_counter
    times = [float("inf")] * len(fns)
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            t0 = clock()
            fn()
            times[i] = min(times[i], clock() - t0)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--events", type=int, default=None, help="default 200,000")
    parser.add_argument("--turns", type=int, default=None, help="workloads; default 20,000")
    parser.add_argument("--repeat", type=int, default=None, help="default 5")
    parser.add_argument("--quick", action="store_true", help="smaller, best of 3")
    parser.add_argument("--before", default="b04f568", help="git revision of the old module")
    args = parser.parse_args()
    n_events = args.events or (50_000 if args.quick else 200_000)
    turns = args.turns or (4_000 if args.quick else 20_000)
    repeat = args.repeat or (3 if args.quick else 5)
    events = make_events(n_events)
    grouped = groups_of(events)
    encoded = [(type(e), codec.encode(e), t) for e, t in events]
    n, g = len(events), len(grouped)
    rows: list[tuple[str, list[float], str]] = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        old = before_module(args.before, d)
        has_old = old is not None

        def trio(raw: Callable[[], object], theirs: Callable[[], object],
                 before: Callable[[], object], ours: Callable[[], object], cpu: bool
                 ) -> list[float]:
            fns = [raw, theirs, *([before] if has_old else []), ours]
            times = best(fns, repeat, cpu)
            return times if has_old else [*times[:2], float("nan"), times[2]]

        for live in (False, True):
            kind = "live" if live else "bulk"
            raw_p, mcap_p, ours_p = d / f"raw_{kind}.mcap", d / f"m_{kind}.mcap", d / f"{kind}.mcap"
            times = trio(lambda: raw_write(raw_p, encoded, not live),  # noqa: B023
                         lambda: mcap_write(mcap_p, grouped, live),  # noqa: B023
                         lambda: before_write(old, d / f"o_{kind}.mcap", grouped, live),  # noqa: B023
                         lambda: dalog_write(ours_p, grouped, live), cpu=False)  # noqa: B023
            what = (f"live write, a chunk per group ({g:,} groups, "
                    f"{os.path.getsize(ours_p) / 1e6:.1f} MB)" if live else
                    f"bulk write ({os.path.getsize(ours_p) / 1e6:.1f} MB)")
            rows.append((what, [n / t for t in times], "ev/s"))
        old_read = old.read_events if old is not None else read_events
        for label, path in (("bulk file", d / "bulk.mcap"), ("live file", d / "live.mcap"),
                            ("old unchunked live file", d / "raw_live.mcap")):
            assert raw_read(path) == n == count(read_events(path)) == count(
                mcap_read_events(path)) == count(old_read(path))
            times = trio(lambda: raw_read(path),  # noqa: B023
                         lambda: count(mcap_read_events(path)),  # noqa: B023
                         lambda: count(old_read(path)),  # noqa: B023
                         lambda: count(read_events(path)), cpu=True)  # noqa: B023
            rows.append((f"read+decode, {label}", [n / t for t in times], "ev/s"))
        from dalog.mcap import write_recording
        from dalog.replication.simulate import simulate

        session = d / "session.mcap"
        write_recording(session, simulate("patient", "stepwise", seed=1, turns=turns))
        for label, work in (("table", table_work), ("sweep, P = 100", sweep_work)):
            times = trio(lambda: raw_read(session),
                         lambda: work(mcap_read_events(session), session),  # noqa: B023
                         lambda: work(old_read(session), session),  # noqa: B023
                         lambda: work(read_events(session), session), cpu=True)  # noqa: B023
            rows.append((f"workload: {label} ({turns:,} turns)", [1 / t for t in times],
                         "files/s"))
    print(f"{n:,} events ({g:,} live groups), best of {repeat}; dalog before = "
          f"dalog/mcap_io.py at {args.before}\n")
    print("| operation | raw mcap | mcap doing dalog's job | dalog before | dalog "
          "| dalog / mcap's job | dalog / before | dalog / raw | unit |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---|")
    for name, (raw, theirs, before, ours), unit in rows:
        fmt = ",.0f" if unit == "ev/s" else ".2f"
        print(f"| {name} | {raw:{fmt}} | {theirs:{fmt}} | {before:{fmt}} | {ours:{fmt}} | "
              f"**{ours / theirs:.2f}x** | {ours / before:.2f}x | {ours / raw:.2f}x | {unit} |")

if __name__ == "__main__":
    main()
