"""Replay throughput against a raw copy with mcap alone, measured in the same run.

A simulated stepwise session (``patient`` persona stretched to N turns) is written as a
bulk recording. Then, alternately and best of several:

* **raw copy**: mcap's own reader (``iter_messages(log_time_order=False)``) and writer
  copy every message's bytes into a new file with the same schemas, channels and chunking
  (no decoding, no dalog types): the floor for reading and writing the file once;
* **replay**: ``dalog.replay.files.replay_file`` with a changed parameter (read, decode, forced
  re-reduction, encode, validate, write).

Target: replay time <= 1.5x the raw copy.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def raw_copy(src: Path, dst: Path) -> int:
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    n = 0
    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        w = Writer(out, compression=CompressionType.ZSTD)
        w.start(profile="dalog", library="bench")
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.id not in channels:
                if schema is not None and schema.id not in schemas:
                    schemas[schema.id] = w.register_schema(schema.name, schema.encoding,
                                                           schema.data)
                channels[channel.id] = w.register_channel(
                    channel.topic, channel.message_encoding,
                    schemas[schema.id] if schema is not None else 0)
            w.add_message(channels[channel.id], message.log_time, message.data,
                          message.publish_time, message.sequence)
            n += 1
        w.finish()
    return n


def main() -> None:
    from dalog.mcap import write_recording
    from dalog.replay.files import replay_file
    from dalog.replication.simulate import simulate

    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    turns = 2_000 if args.quick else 10_000
    reps = 3 if args.quick else 5
    with tempfile.TemporaryDirectory() as d:
        src = Path(d) / "src.mcap"
        stream = simulate("patient", "stepwise", seed=3, turns=turns)
        write_recording(src, stream, mode="bulk")
        raw_best = rep_best = float("inf")
        n = 0
        for i in range(reps):
            t0 = time.perf_counter()
            n = raw_copy(src, Path(d) / f"raw{i}.mcap")
            raw_best = min(raw_best, time.perf_counter() - t0)
            t0 = time.perf_counter()
            replay_file(src, Path(d) / f"rep{i}.mcap", overrides={"alpha": "0.2"})
            rep_best = min(rep_best, time.perf_counter() - t0)
    ratio = rep_best / raw_best
    print("## Replay (issue 5)\n")
    print(f"{turns:,}-turn stepwise session, {n:,} messages, best of {reps} (alternated):\n")
    print("| step | seconds | turns/s | x raw copy |")
    print("|---|---:|---:|---:|")
    print(f"| raw copy (mcap read + write, no decoding) | {raw_best:.3f} | "
          f"{turns / raw_best:,.0f} | 1.00 |")
    print(f"| dalog replay --set alpha=0.2 | {rep_best:.3f} | {turns / rep_best:,.0f} | "
          f"{ratio:.2f} |")
    print(f"\nTarget: replay <= 1.5x the raw copy: {'met' if ratio <= 1.5 else 'MISSED'}.")


if __name__ == "__main__":
    main()
