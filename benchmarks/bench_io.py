"""Benchmark of dalog's MCAP adapter against raw mcap on the same bytes.

Writes and reads a realistic recording of 200,000 events (per turn: perception, utterance,
decision, reward and three Q snapshots; a session start and end) with
:mod:`dalog.mcap_io`, and the same pre-encoded messages with raw ``mcap`` (no dalog types):

* bulk write:    RecordingWriter(mode="bulk").write  vs  Writer.add_message (zstd chunks)
* durable write: RecordingWriter(mode="durable")     vs  unchunked add_message + flush()
* read+decode:   read_events (typed, validated)      vs  make_reader(f).iter_messages(
                                                         log_time_order=False), no decoding

Run: ``.venv/bin/python benchmarks/bench_io.py [--events N] [--repeat R] [--quick]``
(``--quick``: 50,000 events, best of 3). Prints a markdown table: best of R runs, raw and
dalog run alternately in the same process so that both see the same machine load.

The bulk writer compresses each chunk on a worker thread (zstd and CRC release the GIL)
while the next one is built, so on a machine with a free second core its compression is
off the writing thread; raw mcap's Writer compresses inline.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from dalog import codec
from dalog import events as ev
from dalog.mcap_io import BULK_CHUNK_SIZE, RecordingWriter, read_events

OBJECTS = ("apple", "banana")
WORDS = ("apple", "banana", "tasty")
PARTICLES = ("yo", "ne", "ka")
MOTIONS = ("nod", "shake", "tilt")
SPEECH = ("yes", "no", "silence")


def make_events(n: int) -> list[tuple[ev.Event, int]]:
    """A stepwise-learner-like session of about ``n`` events with their log times (ns)."""
    world = ev.World(name="paper", objects=OBJECTS, words=WORDS, particles=PARTICLES,
                     true_pairs=tuple(ev.Pair(o, w) for o in OBJECTS for w in (o, "tasty")))
    out: list[tuple[ev.Event, int]] = []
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


def _raw_write(path: Path, encoded: list[tuple[type[ev.Event], bytes, int]],
               durable: bool) -> None:
    with open(path, "wb") as f:
        if durable:
            w = Writer(f, use_chunking=False, compression=CompressionType.NONE,
                       index_types=IndexType.ALL)
        else:
            w = Writer(f, chunk_size=BULK_CHUNK_SIZE, compression=CompressionType.ZSTD,
                       index_types=IndexType.ALL)
        w.start("dalog", "raw")
        if durable:
            w.flush()  # type: ignore[no-untyped-call]
        channels: dict[type[ev.Event], int] = {}
        for cls, data, t in encoded:
            ch = channels.get(cls)
            if ch is None:
                sid = w.register_schema(ev.schema_name(cls), "jsonschema",
                                        codec.schema_bytes(cls))
                ch = channels[cls] = w.register_channel(ev.TOPICS[cls], "json", sid)
            w.add_message(ch, t, data, t, 0)
            if durable:
                w.flush()  # type: ignore[no-untyped-call]
        w.finish()  # type: ignore[no-untyped-call]


def _raw_read(path: Path) -> int:
    n = 0
    with open(path, "rb") as f:
        for _ in make_reader(f).iter_messages(log_time_order=False):
            n += 1
    return n


def _dalog_write(path: Path, events: list[tuple[ev.Event, int]], mode: str) -> None:
    with RecordingWriter(path, mode="durable" if mode == "durable" else "bulk",
                         overwrite=True) as w:
        for event, t in events:
            w.write(event, t)


def _dalog_read(path: Path) -> int:
    n = 0
    for _ in read_events(path):
        n += 1
    return n


def _best(raw: Callable[[], object], mine: Callable[[], object],
          repeat: int) -> tuple[float, float]:
    """Best times of raw and dalog, run alternately so that both see the same machine load."""
    best = [float("inf"), float("inf")]
    for _ in range(repeat):
        for i, fn in enumerate((raw, mine)):
            t0 = time.perf_counter()
            fn()
            best[i] = min(best[i], time.perf_counter() - t0)
    return best[0], best[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--events", type=int, default=None, help="default 200,000")
    parser.add_argument("--repeat", type=int, default=None, help="default 5")
    parser.add_argument("--quick", action="store_true", help="50,000 events, best of 3")
    args = parser.parse_args()
    if args.events is None:
        args.events = 50_000 if args.quick else 200_000
    if args.repeat is None:
        args.repeat = 3 if args.quick else 5
    events = make_events(args.events)
    n = len(events)
    encoded = [(type(e), codec.encode(e), t) for e, t in events]
    rows: list[tuple[str, float, float, str]] = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for mode in ("bulk", "durable"):
            raw_path, dalog_path = d / f"raw_{mode}.mcap", d / f"dalog_{mode}.mcap"
            raw, mine = _best(
                lambda: _raw_write(raw_path, encoded, mode == "durable"),  # noqa: B023
                lambda: _dalog_write(dalog_path, events, mode),  # noqa: B023
                args.repeat)
            size = os.path.getsize(dalog_path)
            rows.append((f"{mode} write ({size / 1e6:.1f} MB)", n / raw, n / mine,
                         ">= 50,000 ev/s" if mode == "durable" else ">= 0.8x raw"))
        for mode in ("bulk", "durable"):
            path = d / f"dalog_{mode}.mcap"
            assert _raw_read(path) == n and _dalog_read(path) == n
            raw, mine = _best(lambda: _raw_read(path), lambda: _dalog_read(path),  # noqa: B023
                              args.repeat)
            rows.append((f"read+decode, {mode} file", n / raw, n / mine, ">= 0.8x raw"))
    print(f"{n:,} events, best of {args.repeat}\n")
    print("| operation | raw mcap (ev/s) | dalog (ev/s) | dalog/raw | target |")
    print("|---|---:|---:|---:|---|")
    for name, raw_rate, rate, target in rows:
        print(f"| {name} | {raw_rate:,.0f} | {rate:,.0f} | {rate / raw_rate:.2f}x | {target} |")


if __name__ == "__main__":
    main()
