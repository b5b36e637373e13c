"""The line protocol never crashes on what a robot may send: only dalog errors, or a reply."""

from __future__ import annotations

import io
import itertools
import json
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dalog import Session
from dalog.errors import DalogError
from dalog.record.drivers import jsonl

JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-3, 3) | st.floats(allow_nan=False)
    | st.sampled_from(["apple", "banana", "cherry", "ringo da yo", "+", "-", "perception",
                       "utterance", "reward", "correction", "end"]) | st.text(max_size=8),
    lambda children: st.lists(children, max_size=3)
    | st.dictionaries(st.sampled_from(["type", "object", "text", "value", "target", "word",
                                       "particle", "source", "confidence", "reason"]),
                      children, max_size=4),
    max_leaves=8)

MESSAGES = st.one_of(
    JSON,
    st.fixed_dictionaries({"type": st.sampled_from(
        ["perception", "utterance", "reward", "correction"])},
        optional={"object": st.sampled_from(["apple", "banana", "cherry", 3]),
                  "text": st.sampled_from(["ringo da yo", "banana desu ka", "xyz", 1]),
                  "value": st.sampled_from([1, -1, "+", "-", 0, True, None]),
                  "target": st.sampled_from(["perception", "utterance", "nose"]),
                  "word": st.sampled_from(["apple", "tasty", "plum"]),
                  "particle": st.sampled_from(["yo", "ka", "wa"]),
                  "confidence": st.sampled_from([0.5, 2.0, "high", None])}))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                   HealthCheck.function_scoped_fixture])
@given(st.lists(MESSAGES, max_size=25))
def test_any_sequence_of_lines_only_replies_or_raises_dalog_errors(
        tmp_path: Path, msgs: list[object]) -> None:
    clock = itertools.count(0, 1_000_000)
    f = tmp_path / "fuzz.mcap"
    with Session(f, participant="F", seed=1, overwrite=True, clock=lambda: next(clock)) as s:
        for msg in msgs:
            try:
                replies = jsonl.handle(s, msg)
            except DalogError:
                continue
            assert all(r["type"] == "decision" for r in replies)


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.text(max_size=40) | MESSAGES.map(json.dumps), max_size=20))
def test_run_answers_every_bad_line_with_an_error_object(tmp_path: Path,
                                                         lines: list[str]) -> None:
    out = io.StringIO()
    clock = itertools.count(0, 1_000_000)
    with Session(tmp_path / "run.mcap", participant="F", seed=2, overwrite=True,
                 clock=lambda: next(clock)) as s:
        jsonl.run(s, [ln.replace("\n", " ") for ln in lines], out)
    replies = [json.loads(x) for x in out.getvalue().splitlines()]
    assert replies[0]["type"] == "ready"
    assert {r["type"] for r in replies} <= {"ready", "decision", "error"}


# ---------------------------------------------------------------------------- bytes

_GOOD = [b'{"type":"perception","object":"apple"}', b'{"type":"utterance","text":"ringo da yo"}',
         b'{"type":"reward","value":1}', b'{"type":"undo"}', b'{"type":"reward","value":"-"}',
         b'{"type":"correction","target":"utterance","text":"banana da ne"}']
_HOSTILE = [b"\xff", b"\x00", b'{"type":"utterance","text":"\xff\xfe"}', b"[" * 100_000,
            b"{" * 5000, b"9" * 100_000, b'{"type":"reward","value":' + b"9" * 10_000 + b"}",
            b'{"type":"utterance","text":"' + b"a" * 5000 + b'"}', b'"\\ud800"',
            b'{"type":"correction","target":"utterance","text":"ringo da yo","reason":[1]}',
            b'{"type":"perception","object":"apple","confidence":1e999}']


@settings(max_examples=120, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(st.lists(st.sampled_from(_GOOD) | st.sampled_from(_HOSTILE) | st.binary(max_size=60),
                max_size=25))
def test_any_bytes_get_replies_and_error_objects_and_the_file_verifies(
        tmp_path: Path, lines: list[bytes]) -> None:
    from dalog.mcap import read_events
    from dalog.replay.files import verify_file

    out = io.StringIO()
    clock = itertools.count(0, 1_000_000)
    f = tmp_path / "bytes.mcap"
    data = b"\n".join(lines) + b"\n"
    with Session(f, participant="F", seed=3, overwrite=True, clock=lambda: next(clock)) as s:
        jsonl.run(s, io.BytesIO(data), out)
    replies = [json.loads(x) for x in out.getvalue().splitlines()]
    assert replies[0]["type"] == "ready"
    assert {r["type"] for r in replies} <= {"ready", "decision", "error", "undone"}
    assert not any("internal error" in r.get("message", "") for r in replies)
    assert not any(r.get("fatal") for r in replies)
    # every error names a line that exists
    n_lines = data.count(b"\n")
    assert all(1 <= r["line"] <= n_lines for r in replies if r["type"] == "error")
    assert verify_file(f).ok
    assert sum(1 for _ in read_events(f)) >= 2


def test_an_overlong_line_is_discarded_with_one_error_and_bounded_memory() -> None:
    big = b'{"type":"utterance","text":"' + b"x" * (jsonl.MAX_LINE * 3) + b'"}'
    lines = list(jsonl.read_lines(io.BytesIO(b"a\n" + big + b"\nb\n" + big)))
    assert lines == [b"a", None, b"b", None]
    exact = b"y" * jsonl.MAX_LINE
    assert list(jsonl.read_lines(io.BytesIO(exact + b"\n" + exact + b"y"))) == [exact, None]


class _Trickle(io.RawIOBase):
    """A stream that gives one byte per read, as a slow pipe may."""

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.pos = 0

    def readable(self) -> bool:
        return True

    def read1(self, n: int = -1) -> bytes:
        b = self.data[self.pos:self.pos + 1]
        self.pos += 1
        return b


@given(st.lists(st.binary(max_size=20).filter(lambda b: b"\n" not in b), max_size=10),
       st.integers(1, 30))
def test_read_lines_is_the_same_whatever_the_pieces(chunks: list[bytes], limit: int) -> None:
    data = b"\n".join(chunks)
    expected = [c if len(c) <= limit else None for c in data.split(b"\n")]
    if data.endswith(b"\n") or not data:
        expected = expected[:-1] if expected and expected[-1] == b"" else expected
    assert list(jsonl.read_lines(_Trickle(data), max_line=limit)) == expected  # type: ignore[arg-type]
    assert list(jsonl.read_lines(io.BytesIO(data), max_line=limit)) == expected
