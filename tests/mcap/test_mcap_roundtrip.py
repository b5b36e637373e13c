"""Round trips through dalog.mcap: every valid event comes back equal, in order.

Also: the files are ordinary typed MCAP (mcap's own reader sees the same messages,
schemas, metadata), and the fast decoder agrees with msgspec's validating decoder.
The generated streams are any events in any order (framing, not meaning): they are read
back lenient, the protocol warning filtered.
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path
from typing import Any

import msgspec
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from dalog import events as ev
from dalog.events import codec
from dalog.mcap import (
    LIBRARY,
    PROFILE,
    SESSION_METADATA,
    Message,
    ProtocolViolationWarning,
    open_recording,
    read_events,
    read_messages,
    session_start,
    write_recording,
)
from dalog.mcap.decode import fast_decoder
from dalog.mcap.validate import REBUILD_EVERY, fast_validator
from dalog.mcap.validate import known_names_decoder as _known_names_decoder

from strategies import event_of, event_streams, events, timed_streams

MODES = ("durable", "bulk")
FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _roundtrip(messages: list[tuple[ev.Event, int]], mode: str) -> list[Message]:
    buf = io.BytesIO()
    write_recording(buf, messages, mode=mode)  # type: ignore[arg-type]
    buf.seek(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ProtocolViolationWarning)
        return list(read_messages(buf, lenient=True))


@given(events())
def test_strategies_build_only_valid_events(event: ev.Event) -> None:
    """tests/strategies.py must never build an event that dalog's own decoder rejects."""
    assert codec.decode(type(event), codec.encode(event)) == event


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("cls", ev.EVENT_TYPES, ids=lambda c: c.__name__)
def test_any_event_of_every_type_round_trips(cls: type[ev.Event], mode: str) -> None:
    """Any valid event of each type, written alone and read back, equals itself."""

    @FAST
    @given(event_of(cls), st.integers(min_value=0, max_value=2**64 - 1))
    def check(event: ev.Event, log_time: int) -> None:
        [message] = _roundtrip([(event, log_time)], mode)
        assert message == Message(event, ev.TOPICS[cls], log_time)
        assert type(message.event) is cls

    check()


@pytest.mark.parametrize("mode", MODES)
@settings(max_examples=60, deadline=None)
@given(stream=timed_streams())
def test_streams_round_trip_in_write_order(mode: str, stream: list[tuple[ev.Event, int]]) -> None:
    """A stream comes back in write order (not log-time order), with topics and log times."""
    got = _roundtrip(stream, mode)
    assert [(m.event, m.log_time_ns) for m in got] == stream
    assert [m.topic for m in got] == [ev.TOPICS[type(e)] for e, _ in stream]


@settings(max_examples=20, deadline=None)
@given(stream=event_streams())
def test_log_time_order_is_not_imposed(stream: list[ev.Event]) -> None:
    """Decreasing log times are kept as written: the reader never sorts."""
    timed = [(e, 10**9 - i) for i, e in enumerate(stream)]
    assert [m.event for m in _roundtrip(timed, "bulk")] == stream


@pytest.mark.parametrize("mode", MODES)
def test_a_file_on_disk_is_ordinary_typed_mcap(tmp_path: Path, mode: str) -> None:
    """mcap's own (indexed) reader sees the same messages, one schema per topic, the
    header profile and the dalog.session metadata; dalog reads it back the same."""
    stream = _sample_stream()
    path = tmp_path / "s.mcap"
    write_recording(path, stream, mode=mode)  # type: ignore[arg-type]
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        assert (header.profile, header.library) == (PROFILE, LIBRARY)
        got = []
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert schema is not None
            assert (schema.encoding, channel.message_encoding) == ("jsonschema", "json")
            cls = codec.TYPES_BY_SCHEMA[schema.name]
            assert schema.data == codec.schema_bytes(cls)
            assert channel.topic == ev.TOPICS[cls]
            got.append((codec.decode(cls, message.data), message.log_time))
        assert got == stream
        summary = reader.get_summary()
        assert summary is not None
        by_topic = {c.topic: summary.schemas[c.schema_id].name
                     for c in summary.channels.values()}
        assert len(by_topic) == len(summary.channels)  # one schema per topic
        assert by_topic["/session/start"] == "dalog.SessionStart"
        assert by_topic["/session/end"] == "dalog.SessionEnd"
        # both modes have zstd chunks with an index; a live file has one per group
        # (write_recording writes each event alone: a group of one)
        assert summary.chunk_indexes and all(
            c.compression == "zstd" for c in summary.chunk_indexes)
        if mode == "durable":
            assert len(summary.chunk_indexes) == len(stream)
        [metadata] = list(reader.iter_metadata())
    start = stream[0][0]
    assert isinstance(start, ev.SessionStart)
    assert metadata.name == SESSION_METADATA
    assert metadata.metadata["learner"] == start.learner
    assert metadata.metadata["participant"] == start.participant
    assert metadata.metadata["seed"] == str(start.seed)
    assert msgspec.json.decode(metadata.metadata["params"]) == start.params
    assert metadata.metadata["schema_version"] == str(ev.SCHEMA_VERSION)

    rec = open_recording(path)
    assert (rec.finished, rec.trailing_bytes) == (True, 0)
    assert rec.metadata() == [(metadata.name, metadata.metadata)]
    assert list(read_events(path)) == [e for e, _ in stream]
    assert session_start(path) == start


def _sample_stream() -> list[tuple[ev.Event, int]]:
    world = ev.World(name="paper", objects=("apple", "banana"), words=("apple", "tasty"),
                     particles=("ka",), true_pairs=(ev.Pair("apple", "apple"),))
    block = ev.BlockChoice(state="ka_yes", action="nod", probabilities={"nod": 0.7, "shake": 0.3},
                           draw=0.25)
    events_: list[ev.Event] = [
        ev.SessionStart(rng="dalog.rng.v2",
            seq=0, turn=0, learner="stepwise", params={"alpha": 0.1, "tau": 0.2},
                        seed=7, world=world, participant="p1", dalog_version="0.1.0"),
        ev.Perception(seq=1, turn=1, object="apple", source="camera", confidence=0.9),
        ev.Utterance(seq=2, turn=1, text="ringo ka", word="apple", particle="ka", label="yes"),
        ev.Decision(seq=3, turn=1, object="apple", word="apple", particle="ka",
                    blocks={"motion": block}, motion="nod", speech="yes"),
        ev.Reward(seq=4, turn=1, value=1, judged_turn=1),
        ev.QSnapshot(seq=5, turn=1, block="motion",
                     states={"ka_yes": {"nod": ev.ActionValue(q=0.5, p=0.7)}}),
        ev.SessionEnd(seq=6, turn=1, reason="completed", turns=1),
    ]
    return [(e, 1_700_000_000_000_000_000 + 10**6 * i) for i, e in enumerate(events_)]


# ------------------------------------------------------------------ fast decoder


def _outcome(decode: Any, data: bytes) -> tuple[str, Any]:
    try:
        return "ok", decode(data)
    except msgspec.ValidationError as exc:
        return "invalid", str(exc)
    except msgspec.DecodeError as exc:
        return "malformed", str(exc)


NASTY: list[Any] = ["Apple", "", "a_b", "a b", "_a", "a9", "é", 1.5, -0.1, 1.0, 0, -1, 2**70,
                    None, True, "yes", "x", {}, [], {"q": 1.0, "p": 0.5}, {"Bad": 1}]


@st.composite
def mutated_messages(draw: st.DrawFn) -> tuple[type[ev.Event], bytes]:
    """A valid event's JSON with one value, key or field replaced, added or removed."""
    event = draw(events())
    obj = msgspec.json.decode(codec.encode(event))
    node: Any = obj
    for _ in range(draw(st.integers(0, 4))):
        children = (list(node.values()) if isinstance(node, dict) else
                    node if isinstance(node, list) else [])
        children = [c for c in children if isinstance(c, dict | list) and c]
        if not children:
            break
        node = draw(st.sampled_from(children))
    if isinstance(node, dict) and node:
        key = draw(st.sampled_from(sorted(node)))
        action = draw(st.sampled_from(["value", "rename", "drop", "add"]))
        if action == "value":
            node[key] = draw(st.sampled_from(NASTY))
        elif action == "rename":
            node[draw(st.sampled_from([k for k in NASTY if isinstance(k, str)]))] = node.pop(key)
        elif action == "drop":
            del node[key]
        else:
            node["extra"] = 1
    elif isinstance(node, list) and node:
        node[draw(st.integers(0, len(node) - 1))] = draw(st.sampled_from(NASTY))
    return type(event), msgspec.json.encode(obj)


@settings(max_examples=400, deadline=None)
@given(mutated_messages())
def test_fast_decoder_agrees_with_msgspec_on_corrupted_messages(
        message: tuple[type[ev.Event], bytes]) -> None:
    """The fast path accepts exactly what codec's validating decoder accepts, with the same
    result or the same error message: it may never be more lenient."""
    cls, data = message
    assert _outcome(fast_decoder(cls), data) == _outcome(codec.decoder_for(cls).decode, data)


@settings(max_examples=400, deadline=None)
@given(mutated_messages())
def test_fast_validator_agrees_with_msgspec_on_corrupted_messages(
        message: tuple[type[ev.Event], bytes]) -> None:
    """The writer's check refuses exactly what codec's validating decoder refuses, with
    the same error message; it accepts (returns None) exactly what the decoder accepts."""
    cls, data = message
    got = _outcome(fast_validator(cls), data)
    expected = _outcome(codec.decoder_for(cls).decode, data)
    assert got == (("ok", None) if expected[0] == "ok" else expected)


@settings(max_examples=400, deadline=None)
@given(mutated_messages())
def test_the_known_names_decoder_accepts_nothing_msgspec_refuses(
        message: tuple[type[ev.Event], bytes]) -> None:
    """The decoder of names already seen (the writer's first check) is never more lenient
    than the real decoder, whatever names it knows."""
    cls, data = message
    fast_validator(cls)(codec.encode(_valid(cls)))  # some names are known
    known = _known_names_decoder(cls)
    assert known is not None
    if _outcome(known, data)[0] == "ok":
        assert _outcome(codec.decoder_for(cls).decode, data)[0] == "ok"


def _valid(cls: type[ev.Event]) -> ev.Event:
    return next(e for e, _ in _sample_stream() if type(e) is cls) if cls in {
        type(e) for e, _ in _sample_stream()} else _OTHERS[cls]


_OTHERS: dict[type[ev.Event], ev.Event] = {
    ev.Correction: ev.Correction(seq=1, turn=1, target="perception", object="apple"),
    ev.StateSplit: ev.StateSplit(seq=1, turn=1, block="motion", parent="ka",
                                 children=("ka_yes", "ka_no"), action="nod", probability=0.5),
    ev.PolicyChange: ev.PolicyChange(seq=1, turn=1, policy="memo", old="a", new="b"),
    ev.Undo: ev.Undo(seq=1, turn=1, undone_seq=0),
}


def test_a_new_name_is_learned_and_then_decoded_in_msgspec() -> None:
    """A valid message with a name never seen is accepted through the pattern check, and
    the known-names decoder is rebuilt with it (after a few such rejections at most)."""
    validator = fast_validator(ev.PolicyChange)
    validator(codec.encode(_OTHERS[ev.PolicyChange]))
    assert validator.known is not None
    fresh = ev.PolicyChange(seq=1, turn=1, policy="zzfreshname", old="a", new="b")
    data = codec.encode(fresh)
    assert _outcome(validator.known, data)[0] == "invalid"
    for _ in range(REBUILD_EVERY):
        validator(data)  # accepted: no exception
    assert _outcome(validator.known, data)[0] == "ok"
    bad = codec.encode(ev.PolicyChange(seq=1, turn=1, policy="Zz", old="a", new="b"))
    with pytest.raises(msgspec.ValidationError, match="regex"):
        validator(bad)


@settings(max_examples=200, deadline=None)
@given(events())
def test_fast_decoder_returns_the_real_types(event: ev.Event) -> None:
    """Nested Structs come back as dalog's classes, not as the fast path's mirrors."""
    got = fast_decoder(type(event))(codec.encode(event))
    assert got == event

    def walk(value: Any) -> None:
        if isinstance(value, msgspec.Struct):
            assert type(value).__module__ == "dalog.events.types"
            for name in value.__struct_fields__:
                walk(getattr(value, name))
        elif isinstance(value, dict):
            for v in value.values():
                walk(v)
        elif isinstance(value, tuple | list):
            for v in value:
                walk(v)

    walk(got)


@pytest.mark.parametrize("compression", ["LZ4", "NONE", "ZSTD"])
@pytest.mark.parametrize("chunk_size", [200, 1024 * 1024])
def test_files_of_other_mcap_writers_are_read(
        tmp_path: Path, compression: str, chunk_size: int) -> None:
    """Chunks compressed with lz4, uncompressed chunks, many small chunks: the same events."""
    from mcap.writer import CompressionType, Writer

    stream = _sample_stream()
    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=chunk_size, compression=CompressionType[compression])
        w.start("", "another tool")
        channels: dict[type[ev.Event], int] = {}
        for event, t in stream:
            cls = type(event)
            if cls not in channels:
                sid = w.register_schema(ev.schema_name(cls), "jsonschema",
                                        codec.schema_bytes(cls))
                channels[cls] = w.register_channel(ev.TOPICS[cls], "json", sid)
            w.add_message(channels[cls], t, codec.encode(event), t)
        w.finish()  # type: ignore[no-untyped-call]
    assert [(m.event, m.log_time_ns) for m in read_messages(path)] == stream
    assert open_recording(path).library == "another tool"
