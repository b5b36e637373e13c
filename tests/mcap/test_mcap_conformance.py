"""The MCAP conformance suite: dalog's record layer reads every official input as its
.json says, record by record and field by field; dalog's typed layer refuses each of them
(none is a dalog recording) in one line.

The inputs are the ``tests/conformance/data`` folder of foxglove/mcap (416 files, each
with a .json of its records in file order), committed in ``tests/data/mcap-conformance``
(its README says where they come from and how to make them again);
``$DALOG_MCAP_CONFORMANCE`` points the tests at another copy.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import warnings
from pathlib import Path
from typing import Any

import pytest
from mcap.stream_reader import StreamReader

from dalog.errors import FileFormatError
from dalog.mcap import _records as r
from dalog.mcap import iter_records, read_events

REPO = Path(__file__).resolve().parents[2]
COMMITTED = REPO / "tests" / "data" / "mcap-conformance"
FOLDER = Path(os.environ.get("DALOG_MCAP_CONFORMANCE", COMMITTED))
CASES = sorted(FOLDER.glob("*/*.json"))


def _value(v: Any) -> Any:
    """A field as the .json writes it: numbers as strings, bytes as lists of strings."""
    if isinstance(v, bytes):
        return [str(b) for b in v]
    if isinstance(v, dict):
        return {str(k): str(x) for k, x in v.items()}
    return str(v)


def _as_json(record: r.Record) -> dict[str, Any]:
    fields = record._asdict()
    if isinstance(record, r.Attachment):
        fields.pop("crc")  # checked by the reader; the .json does not list it
    return {"type": type(record).__name__,
            "fields": [[k, _value(v)] for k, v in sorted(fields.items())]}


def _expected(case: Path) -> list[dict[str, Any]]:
    records: list[dict[str, Any]] = json.loads(case.read_text())["records"]
    return records


def test_the_copy_is_intact() -> None:
    """The committed inputs are byte for byte the files their SHA256SUMS names, and no
    file is missing or added (a line-ending conversion or an edit would fail here)."""
    listed = {}
    for line in (COMMITTED / "SHA256SUMS").read_text().splitlines():
        digest, name = line.split(maxsplit=1)
        listed[name.removeprefix("./")] = digest
    present = {p.relative_to(COMMITTED).as_posix() for p in COMMITTED.rglob("*")
               if p.is_file() and p.name not in ("SHA256SUMS", "README.md")}
    assert present == set(listed)
    changed = [n for n, d in listed.items()
               if hashlib.sha256((COMMITTED / n).read_bytes()).hexdigest() != d]
    assert changed == []


def test_the_whole_suite_is_there() -> None:
    """416 cases, every variant feature among them (a partial copy would pass less)."""
    assert len(CASES) == 416
    features = {f for case in CASES for f in json.loads(case.read_text())["meta"]["variant"][
        "features"]}
    assert features == {"ch", "mx", "st", "rsh", "rch", "ax", "mdx", "chx", "sum", "pad"}


@pytest.mark.parametrize("case", CASES, ids=lambda p: p.stem)
def test_records_field_by_field(case: Path) -> None:
    """Every record in file order (a chunk's records in its place; message indexes are
    not in the .json), with every field the .json lists, equal."""
    got = [_as_json(rec) for rec in iter_records(case.with_suffix(".mcap"))
           if not isinstance(rec, r.MessageIndex)]
    assert got == _expected(case)


def test_chunks_and_message_indexes_agree_with_mcaps_stream_reader() -> None:
    """The records the .json leaves out (chunks, message indexes) equal those of mcap's
    StreamReader, field by field, in every file that has them."""
    compared = 0
    for case in CASES:
        data = case.with_suffix(".mcap").read_bytes()
        ours = [rec for rec in iter_records(io.BytesIO(data), chunks="emit")
                if isinstance(rec, r.Chunk | r.MessageIndex)]
        theirs = [rec for rec in StreamReader(io.BytesIO(data), emit_chunks=True,
                                              validate_crcs=True).records
                  if type(rec).__name__ in ("Chunk", "MessageIndex")]
        assert len(ours) == len(theirs), case.name
        for mine, other in zip(ours, theirs, strict=True):
            if isinstance(mine, r.Chunk):
                assert (mine.message_start_time, mine.message_end_time,
                        mine.uncompressed_size, mine.uncompressed_crc, mine.compression,
                        mine.records) == (other.message_start_time, other.message_end_time,
                                          other.uncompressed_size, other.uncompressed_crc,
                                          other.compression, other.data), case.name
            else:
                assert (mine.channel_id, list(mine.records)) == (
                    other.channel_id, other.records), case.name
            compared += 1
    assert compared > 100


def test_chunks_emitted_and_expanded_together() -> None:
    """``chunks="both"`` gives each chunk and then its records, which are what
    ``"expand"`` gives in its place."""
    for case in CASES:
        if "-ch" not in case.stem:
            continue
        both = list(iter_records(case.with_suffix(".mcap"), chunks="both"))
        expanded = list(iter_records(case.with_suffix(".mcap")))
        assert [x for x in both if not isinstance(x, r.Chunk)] == expanded
        assert any(isinstance(x, r.Chunk) for x in both)


@pytest.mark.parametrize("case", CASES, ids=lambda p: p.stem)
def test_the_typed_layer_refuses_them_in_one_line(case: Path) -> None:
    """None is a dalog recording (no profile, schema 'Example', or no messages at all):
    one FileFormatError saying so, naming the file, never another exception."""
    path = case.with_suffix(".mcap")
    with warnings.catch_warnings(), pytest.raises(FileFormatError) as info:
        warnings.simplefilter("ignore")
        list(read_events(path))
    message = str(info.value)
    assert "\n" not in message and str(path) in message
    assert "not a dalog recording" in message
