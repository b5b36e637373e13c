"""Hostile recordings, one fault each, for the agreement test and the soak: the protocol
violations of :mod:`violations`, and files damaged below the protocol (a flipped bit in a
live file, a duplicate seq on a topic readers skip, a zstd bomb, a chunk claiming 2**62
bytes, a file cut in half or before its first message, random bytes, an MCAP with no
message), and two that must read (a valid file, a crash's torn tail)."""

from __future__ import annotations

import io
import os
import random
import struct
from pathlib import Path

import violations
import zstandard

from dalog import events as ev
from dalog.events import codec
from dalog.mcap import _records as r
from dalog.mcap import read_events
from dalog.mcap._records import MAGIC

#: the files every read command must read (it refuses every other): the valid base, a
#: crash's torn tail, and a finished file cut in half (its whole chunks: a prefix)
ACCEPTED = {"valid": True, "torn-tail": True, "cut-in-half": True}


def _head() -> bytes:
    return MAGIC + r.record(r.OP_HEADER, r.mcap_string("dalog") + r.mcap_string("test"))


def _tail() -> bytes:
    return (r.record(r.OP_DATA_END, struct.pack("<I", 0))
            + r.record(r.OP_FOOTER, struct.pack("<QQI", 0, 0, 0)) + MAGIC)


def _chunk(stored: bytes, size: int, compression: str = "zstd") -> bytes:
    return r.record(r.OP_CHUNK, struct.pack("<QQQI", 0, 0, size, 0)
                    + r.mcap_string(compression) + struct.pack("<Q", len(stored)) + stored)


def _duplicate_seq(path: Path) -> Path:
    """A valid session whose third reward's first Q snapshot repeats the reward's seq:
    a fault on a topic that replay and table leave undecoded."""
    from mcap.writer import CompressionType, Writer

    events = violations.base()
    rewards = [i for i, e in enumerate(events) if isinstance(e, ev.Reward)]
    dup = rewards[2]
    seqs, s = [], 0
    for i in range(len(events)):
        seqs.append(seqs[-1] if i == dup + 1 else s)
        s += i != dup
    with path.open("wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="dalog", library="test")
        channels: dict[type[ev.Event], int] = {}
        for i, e in enumerate(events):
            cls = type(e)
            if cls not in channels:
                sid = w.register_schema(ev.schema_name(cls), "jsonschema",
                                        codec.schema_bytes(cls))
                channels[cls] = w.register_channel(ev.TOPICS[cls], "json", sid)
            data = codec.encode(_with_seq(e, seqs[i]))
            w.add_message(channels[cls], log_time=10**9 * (i + 1), data=data,
                          publish_time=10**9 * (i + 1), sequence=seqs[i])
        w.finish()
    return path


def _with_seq(e: ev.Event, seq: int) -> ev.Event:
    import msgspec

    return msgspec.structs.replace(e, seq=seq)


def _live(path: Path, turns: int = 8) -> bytes:
    """A live session killed after ``turns`` turns: its bytes (no footer)."""
    from dalog.record.session import Session

    s = Session(path, participant="H", seed=1)
    for _ in range(turns):
        s.perceive("apple")
        s.hear("ringo da yo")
        s.reward(1)
    s._release()  # as SIGKILL leaves it: every group written, no footer
    return path.read_bytes()


def _bomb(inflated: int) -> bytes:
    out = io.BytesIO()
    with zstandard.ZstdCompressor(level=3, write_content_size=False).stream_writer(
            out, closefd=False) as writer:
        block = bytes(1 << 20)
        for _ in range(inflated >> 20):
            writer.write(block)
    return out.getvalue()


def corpus(folder: Path) -> dict[str, Path]:
    """Every hostile file as ``folder/NAME.mcap``; :data:`ACCEPTED` says which read."""
    folder.mkdir(parents=True, exist_ok=True)
    out = dict(violations.corpus(folder / "violations"))
    live = _live(folder / "live-source.mcap")
    flipped = bytearray(live)
    flipped[len(live) // 2] ^= 0x10
    files = {
        "bit-flip": bytes(flipped),
        "torn-tail": live + live[200:260],  # an incomplete group after the last whole one
        "cut-before-first-message": live[:64],
        "random-bytes": random.Random(7).randbytes(4096),
        "no-messages": _head() + _tail(),
        "zstd-bomb": _head() + _chunk(_bomb(64 << 20), 1 << 20) + _tail(),
        "chunk-claims-2-62": _head() + _chunk(b"\x00" * 16, 2**62) + _tail(),
    }
    valid = out["valid"].read_bytes()
    files["cut-in-half"] = valid[:len(valid) // 2]
    for name, data in files.items():
        (folder / f"{name}.mcap").write_bytes(data)
        out[name] = folder / f"{name}.mcap"
    out["duplicate-seq"] = _duplicate_seq(folder / "duplicate-seq.mcap")
    os.remove(folder / "live-source.mcap")
    assert len(list(read_events(out["valid"]))) > 40
    return out
