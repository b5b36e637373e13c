"""The line protocol never crashes on what a robot may send: only dalog errors, or a reply."""

from __future__ import annotations

import io
import itertools
import json
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dalog import Session
from dalog.drivers import jsonl
from dalog.errors import DalogError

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
