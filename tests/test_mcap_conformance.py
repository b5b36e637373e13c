"""The MCAP conformance suite: dalog's record layer reads every official input as its
.json says, record by record and field by field; dalog's typed layer refuses each of them
(none is a dalog recording) in one line.

The inputs are the ``tests/conformance/data`` folder of foxglove/mcap (416 files, each
with a .json of its records in file order). They are looked for in
``$DALOG_MCAP_CONFORMANCE``, else in ``shared/mcap-conformance`` beside the repository
(``<repo>/../shared/mcap-conformance``) or beside a folder above it (a git worktree);
the tests skip, saying where they looked, only when the folder is absent.
"""

from __future__ import annotations

import io
import json
import os
import warnings
from pathlib import Path
from typing import Any

import pytest
from mcap.stream_reader import StreamReader

from dalog.errors import FileFormatError
from dalog.mcap import iter_records, read_events
from dalog.mcap import records as r

REPO = Path(__file__).resolve().parents[1]


def _folder() -> Path:
    if "DALOG_MCAP_CONFORMANCE" in os.environ:
        return Path(os.environ["DALOG_MCAP_CONFORMANCE"])
    for above in REPO.parents:
        if (above / "shared" / "mcap-conformance").is_dir():
            return above / "shared" / "mcap-conformance"
    return REPO.parent / "shared" / "mcap-conformance"


FOLDER = _folder()
CASES = sorted(FOLDER.glob("*/*.json")) if FOLDER.is_dir() else []
needs_suite = pytest.mark.skipif(
    not CASES, reason=f"MCAP conformance inputs not found in {FOLDER} (set "
                      "DALOG_MCAP_CONFORMANCE to the folder of foxglove/mcap's "
                      "tests/conformance/data)")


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


@needs_suite
def test_the_whole_suite_is_there() -> None:
    """416 cases, every variant feature among them (a partial copy would pass less)."""
    assert len(CASES) == 416
    features = {f for case in CASES for f in json.loads(case.read_text())["meta"]["variant"][
        "features"]}
    assert features == {"ch", "mx", "st", "rsh", "rch", "ax", "mdx", "chx", "sum", "pad"}


@needs_suite
@pytest.mark.parametrize("case", CASES, ids=lambda p: p.stem)
def test_records_field_by_field(case: Path) -> None:
    """Every record in file order (a chunk's records in its place; message indexes are
    not in the .json), with every field the .json lists, equal."""
    got = [_as_json(rec) for rec in iter_records(case.with_suffix(".mcap"))
           if not isinstance(rec, r.MessageIndex)]
    assert got == _expected(case)


@needs_suite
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


@needs_suite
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


@needs_suite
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
