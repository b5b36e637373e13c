"""The MCAP adapter: the only module of dalog that reads or writes the MCAP format.

A recording is a typed MCAP file, one event per message:

* one channel per event type, on the topic of :data:`dalog.events.TOPICS`. SessionStart and
  SessionEnd share ``/session`` on two channels, one schema each: an MCAP channel has exactly
  one schema, and a message is validated by the schema name of its channel, so a shared
  channel would need a union schema that :mod:`dalog.codec` does not have;
* schema encoding ``jsonschema`` (:func:`dalog.codec.schema_bytes`) named ``dalog.<Type>``;
  message encoding ``json`` (:func:`dalog.codec.encode`); channels and schemas are
  registered on the first event of each type;
* log time = publish time = the ``log_time_ns`` given to :meth:`RecordingWriter.write`;
  the MCAP ``sequence`` field holds ``seq`` modulo 2**32 (the event's ``seq`` is the truth);
* header profile ``dalog`` (a custom profile: "the channels follow dalog's conventions";
  readers of other tools ignore it), library ``dalog <version> (mcap-python/<version>)``;
* the SessionStart is repeated as a metadata record :data:`SESSION_METADATA` so that generic
  tools (``mcap info``, viewers) show who, which learner, which parameters.

Two writing modes:

* ``durable`` (live sessions): *unchunked*, flushed to the OS after every message
  (``os.fsync`` too with ``fsync=True``). A process killed by SIGKILL loses at most the
  message being written. Unchunked because a flushed chunk per message is 4.5x slower
  (measured with mcap 1.6: 257k vs 56k messages/s raw, 22k/s with zstd) and 1.65x bigger
  (chunk record, message index and chunk index per message), and it gains nothing: a live
  file is small and is read linearly. :func:`recover` (or any bulk re-write) adds the index.
* ``bulk`` (derived or simulated files): zstd chunks of :data:`BULK_CHUNK_SIZE`, every index.
  Written by dalog's own :class:`_BulkWriter`: byte for byte what mcap's ``Writer`` writes
  for the same calls, but built with :mod:`struct` into one bytearray per chunk, each chunk
  compressed (zstd and its CRC release the GIL) on a worker thread while the next one is
  built. Encoding and validation included, 0.83x raw mcap's ``add_message`` of the same
  pre-encoded bytes (205k vs 246k events/s; 0.72x if the worker must share one core, as
  with the compression inline); with mcap's Writer it was 0.37x. The durable mode keeps
  mcap's Writer (a record written and flushed at a time is all it does).

Validation: every event is checked before it is written (``validate=False`` skips it, for
trusted producers only) by :func:`fast_validator`: a decoder of the message bytes whose
name-typed strings are Literals of the names already verified (a new name goes through
the pattern check once), so the writer never writes what the reader would refuse.

Ctrl-C: while a writer is open in the main thread under Python's default SIGINT handler, a
SIGINT that lands inside :meth:`RecordingWriter.write` or :meth:`~RecordingWriter.close` is
deferred until that message (or the summary) is complete, then raised as usual: the
writer is never left with half a record, so the ``with`` block still finishes the file.

Reading does not use mcap's readers: they are pure Python (measured: 167k messages/s from
zstd chunks, 265k/s unchunked, *without* decoding), ``make_reader`` fails on a file with no
footer, and each of mcap's exceptions would need converting. It is a tight parser of the
MCAP records of the whole file in memory (:func:`struct.unpack_from`, zstd/lz4, chunk CRCs
checked) that yields only complete records, in file order (= write order), and validates
every message by decoding it into the type its channel's schema names, with
:func:`fast_decoder` (2.5x msgspec's on name-keyed maps, same verdicts). Read + decode to
typed events: 1.4x raw mcap's iteration of a bulk file, 0.9x of a durable one
(``benchmarks/bench_io.py``). Any problem with a file is a
:class:`~dalog.errors.FileFormatError` naming the file, topic and byte offset; an unfinished
file (no footer, truncated tail) gives one :class:`UnfinishedRecordingWarning` and every
complete message.
"""

from __future__ import annotations

import functools
import io
import itertools
import operator
import os
import re
import secrets
import signal
import struct
import threading
import types
import typing
import warnings
import zlib
from collections.abc import Callable, Container, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import FrameType, TracebackType
from typing import (
    IO,
    Annotated,
    Any,
    Final,
    Literal,
    NamedTuple,
    Self,
    cast,
    get_args,
    get_origin,
)

import msgspec
import zstandard
from mcap.writer import CompressionType, IndexType, Writer

from dalog import __version__, codec, upcast
from dalog import events as ev
from dalog.errors import (
    DalogError,
    FileFormatError,
    OutputExistsError,
    ParameterError,
    ProtocolError,
)

try:
    import lz4.frame as _lz4_frame  # type: ignore[import-untyped]
except ImportError:  # pragma: no cover - lz4 is a dependency of mcap's extras only
    _lz4_frame = None

try:
    from mcap.writer import __version__ as _mcap_version
except ImportError:  # pragma: no cover
    _mcap_version = "unknown"

__all__ = [
    "BULK_CHUNK_SIZE",
    "PROFILE",
    "SESSION_METADATA",
    "DalogWarning",
    "EventValidationError",
    "Message",
    "Mode",
    "Recording",
    "RecordingWriter",
    "RecoverReport",
    "SeqOrderError",
    "UnfinishedRecordingWarning",
    "WriterClosedError",
    "fast_decoder",
    "open_recording",
    "read_events",
    "read_messages",
    "recover",
    "session_start",
    "write_recording",
]

Mode = Literal["durable", "bulk"]
Source = str | os.PathLike[str] | IO[bytes]
Target = str | os.PathLike[str] | IO[bytes]

PROFILE: Final = "dalog"
LIBRARY: Final = f"dalog {__version__} (mcap-python/{_mcap_version})"
SESSION_METADATA: Final = "dalog.session"
SCHEMA_ENCODING: Final = "jsonschema"
MESSAGE_ENCODING: Final = "json"
#: Uncompressed chunk size of bulk files (mcap's default).
BULK_CHUNK_SIZE: Final = 1024 * 1024
#: Largest uncompressed chunk the reader accepts (a corrupt size must not exhaust memory).
MAX_CHUNK_SIZE: Final = 2**31

# ------------------------------------------------------------------------------ errors


class DalogWarning(UserWarning):
    """Root of dalog's warnings."""


class UnfinishedRecordingWarning(DalogWarning):
    """A recording has no footer (a crash or a truncated copy); its complete messages are read."""


class SeqOrderError(ProtocolError, ValueError):
    """An event's ``seq`` does not strictly increase in write order."""


class EventValidationError(DalogError, ValueError):
    """An event (or its log time) cannot be written: the reader would reject it."""


class WriterClosedError(DalogError):
    """A write to a recording writer that is closed."""


# ------------------------------------------------------------------------------ Ctrl-C


class _SigintGuard:
    """Defers SIGINT while the main thread is inside a write, then raises KeyboardInterrupt.

    Installed only over Python's default SIGINT handler (a program with its own handler keeps
    it), from the first open writer in the main thread to the last one closed.
    """

    def __init__(self) -> None:
        self.depth = 0
        self.pending = False
        self.users = 0
        self.installed = False
        self.main_ident: int | None = threading.main_thread().ident

    def acquire(self) -> bool:
        """Called by a writer on open; True if this thread's writes are to be guarded."""
        if threading.get_ident() != self.main_ident:
            return False
        if self.users == 0 and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            signal.signal(signal.SIGINT, self._handle)
            self.installed = True
        self.users += 1
        return True

    def release(self) -> None:
        self.users -= 1
        if self.users == 0 and self.installed:
            if signal.getsignal(signal.SIGINT) == self._handle:
                signal.signal(signal.SIGINT, signal.default_int_handler)
            self.installed = False

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.depth > 0:
            self.pending = True
        else:
            raise KeyboardInterrupt

    def leave(self) -> None:
        self.depth -= 1
        if self.depth == 0 and self.pending:
            self.pending = False
            raise KeyboardInterrupt


_GUARD: Final = _SigintGuard()


# ------------------------------------------------------------------------------ decoding
#
# msgspec checks a ``Meta(pattern=...)`` by calling ``re.Pattern.search`` on every string:
# for dalog's name-keyed maps that is 70% of decoding (QSnapshot: 71k/s validated, 266k/s
# without the patterns). A fast decoder decodes into a mirror of the event's types that has
# every constraint but the patterns, checks the patterns with the same regexes behind a
# cache of the names already seen (a session uses a few dozen), and builds the real Structs.
# Whenever the fast path rejects a message, the real validating decoder decides (and gives
# msgspec's own error message), so the fast path can only be faster, never more lenient.
# tests/test_mcap_roundtrip.py checks that both agree on valid and on corrupted messages.

Conv = Callable[[Any], Any]


class _PatternMismatch(Exception):
    """Internal: a string fails a pattern in the fast path (the real decoder then decides)."""


_NAME_CACHE_LIMIT: Final = 4096


class _Pattern:
    """Checks strings against the patterns of one Meta, remembering the ones that match
    (``ok``; ``order``: the same, in the order first seen)."""

    def __init__(self, patterns: tuple[str, ...]) -> None:
        self.regexes = [re.compile(p) for p in patterns]
        self.ok: set[str] = set()
        self.order: list[str] = []

    def one(self, value: str) -> str:
        if value not in self.ok:
            for regex in self.regexes:
                if regex.search(value) is None:
                    raise _PatternMismatch(value)
            if len(self.ok) < _NAME_CACHE_LIMIT:
                self.ok.add(value)
                self.order.append(value)
        return value

    def many(self, values: Iterable[str]) -> None:
        """Check every string (a dict checks its keys)."""
        if not self.ok.issuperset(values):
            for value in values:
                self.one(value)


def _without_pattern(meta: msgspec.Meta, *also: str) -> msgspec.Meta | None:
    """``meta`` without its pattern (and the constraints named in ``also``)."""
    kwargs = {k: getattr(meta, k) for k in (
        "gt", "ge", "lt", "le", "multiple_of", "min_length", "max_length", "tz", "title",
        "description", "examples", "extra_json_schema", "extra")
        if getattr(meta, k) is not None and k not in also}
    return msgspec.Meta(**kwargs) if kwargs else None


class _Plan(NamedTuple):
    """How to decode one type fast: the mirror type, and how to turn its value into the real
    one (``conv`` None: nothing to do; ``inplace``: conv only checks and returns its input;
    ``pattern``: the type is a pattern-constrained string). ``check`` does conv's checks
    without building anything (None exactly when conv is None), for the writer's validation;
    ``keys``: the type is a dict whose only check is this pattern on its keys."""

    mirror: Any
    conv: Conv | None = None
    inplace: bool = True
    pattern: _Pattern | None = None
    check: Conv | None = None
    keys: _Pattern | None = None


class _Mirror:
    """Builds mirror types (patterns removed), converters back to the real types, and checks
    of the patterns alone."""

    def __init__(self) -> None:
        self.structs: dict[type[msgspec.Struct], _Plan] = {}
        self.patterns: dict[tuple[str, ...], _Pattern] = {}

    def relax(self, tp: Any) -> _Plan:
        origin, args = get_origin(tp), get_args(tp)
        if origin is Annotated:
            return self._annotated(tp, args[0], list(args[1:]))
        if origin is typing.Union or origin is types.UnionType:
            return self._union(tp, args)
        if origin is dict:
            return self._dict(tp, self.relax(args[0]), self.relax(args[1]))
        if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            return self._fixed_tuple(tp, args)
        if origin in (tuple, list, set, frozenset):
            return self._collection(tp, origin, self.relax(args[0]))
        if isinstance(tp, type) and issubclass(tp, msgspec.Struct):
            return self.struct(tp)
        return _Plan(tp)

    def _annotated(self, tp: Any, base: Any, metas: list[Any]) -> _Plan:
        patterns = tuple(m.pattern for m in metas
                         if isinstance(m, msgspec.Meta) and m.pattern is not None)
        inner = self.relax(base)
        if not patterns:
            if inner.conv is None:
                return _Plan(tp)
            return inner._replace(mirror=Annotated[(inner.mirror, *metas)], pattern=None)
        if inner.conv is not None:  # pragma: no cover - msgspec allows patterns on str only
            raise TypeError(f"pattern on a non-string type {tp!r}")
        kept = [k for k in (_without_pattern(m) if isinstance(m, msgspec.Meta) else m
                            for m in metas) if k is not None]
        pattern = self.patterns.get(patterns)
        if pattern is None:
            pattern = self.patterns[patterns] = _Pattern(patterns)
        mirror = Annotated[(inner.mirror, *kept)] if kept else inner.mirror
        return _Plan(mirror, pattern.one, True, pattern, pattern.one)

    def _union(self, tp: Any, args: tuple[Any, ...]) -> _Plan:
        members = [self.relax(a) for a in args]
        if all(m.conv is None for m in members):
            return _Plan(tp)
        table: dict[type, Conv] = {}
        checks: dict[type, Conv] = {}
        for member in members:
            if member.conv is not None and member.check is not None:
                base = member.mirror
                if get_origin(base) is Annotated:
                    base = get_args(base)[0]
                runtime = get_origin(base) or base
                if not isinstance(runtime, type) or runtime in table:  # pragma: no cover
                    raise TypeError(f"cannot dispatch the union {tp!r}")
                table[runtime] = member.conv
                checks[runtime] = member.check

        def union_conv(value: Any) -> Any:
            conv = table.get(type(value))
            return value if conv is None else conv(value)

        def union_check(value: Any) -> None:
            check = checks.get(type(value))
            if check is not None:
                check(value)

        mirror = functools.reduce(operator.or_, (m.mirror for m in members))
        return _Plan(mirror, union_conv, all(m.inplace for m in members), check=union_check)

    def _dict(self, tp: Any, key: _Plan, value: _Plan) -> _Plan:
        if key.conv is None and value.conv is None:
            return _Plan(tp)
        mirror = types.GenericAlias(dict, (key.mirror, value.mirror))
        if key.conv is not None and key.pattern is None:  # pragma: no cover - not in dalog
            raise TypeError(f"unsupported key type in {tp!r}")
        kpat, vconv, vcheck = key.pattern, value.conv, value.check
        if vconv is None:
            assert kpat is not None
            many = kpat.many

            def check_keys(d: dict[str, Any]) -> dict[str, Any]:
                many(d)
                return d

            return _Plan(mirror, check_keys, check=check_keys, keys=kpat)
        if value.inplace:
            inner = value.keys
            if inner is not None:  # dict of dicts with checked keys: one C-level pass
                inner_ok, chain = inner.ok, itertools.chain.from_iterable

                def check_nested(d: dict[Any, Any]) -> dict[Any, Any]:
                    if kpat is not None:
                        kpat.many(d)
                    if not inner_ok.issuperset(chain(d.values())):
                        for v in d.values():
                            vconv(v)
                    return d

                return _Plan(mirror, check_nested, check=check_nested)

            def check_items(d: dict[Any, Any]) -> dict[Any, Any]:
                if kpat is not None:
                    kpat.many(d)
                for v in d.values():
                    vconv(v)
                return d

            return _Plan(mirror, check_items, check=check_items)
        assert vcheck is not None

        def rebuild(d: dict[Any, Any]) -> dict[Any, Any]:
            if kpat is not None:
                kpat.many(d)
            return {k: vconv(v) for k, v in d.items()}

        def check_values(d: dict[Any, Any]) -> None:
            if kpat is not None:
                kpat.many(d)
            for v in d.values():
                vcheck(v)

        return _Plan(mirror, rebuild, False, check=check_values)

    def _fixed_tuple(self, tp: Any, args: tuple[Any, ...]) -> _Plan:
        items = [self.relax(a) for a in args]
        if all(i.conv is None for i in items):
            return _Plan(tp)
        convs = [i.conv for i in items]
        checks = [i.check for i in items]

        def tuple_conv(value: tuple[Any, ...]) -> tuple[Any, ...]:
            return tuple(v if c is None else c(v) for v, c in zip(value, convs, strict=True))

        def tuple_check(value: tuple[Any, ...]) -> None:
            for v, c in zip(value, checks, strict=True):
                if c is not None:
                    c(v)

        mirror = types.GenericAlias(tuple, tuple(i.mirror for i in items))
        return _Plan(mirror, tuple_conv, False, check=tuple_check)

    def _collection(self, tp: Any, origin: Any, item: _Plan) -> _Plan:
        if item.conv is None:
            return _Plan(tp)
        mirror = types.GenericAlias(origin, (item.mirror, ...) if origin is tuple
                                    else (item.mirror,))
        if item.pattern is not None:
            many = item.pattern.many

            def check_strings(value: Any) -> Any:
                many(value)
                return value

            return _Plan(mirror, check_strings, check=check_strings)
        iconv, icheck = item.conv, item.check
        if item.inplace:
            def check_each(value: Any) -> Any:
                for v in value:
                    iconv(v)
                return value

            return _Plan(mirror, check_each, check=check_each)
        assert icheck is not None

        def each_check(value: Any) -> None:
            for v in value:
                icheck(v)

        return _Plan(mirror, lambda value: origin(iconv(v) for v in value), False,
                     check=each_check)

    def struct(self, cls: type[msgspec.Struct]) -> _Plan:
        known = self.structs.get(cls)
        if known is not None:
            return known
        config = cls.__struct_config__
        fields: list[tuple[str, Any] | tuple[str, Any, Any]] = []
        plans: dict[str, _Plan] = {}
        rename: dict[str, str] = {}
        for f in msgspec.structs.fields(cls):
            plan = self.relax(f.type)
            if f.default_factory is not msgspec.NODEFAULT:
                factory = msgspec.field(default_factory=f.default_factory)
                fields.append((f.name, plan.mirror, factory))
            elif f.default is not msgspec.NODEFAULT:
                fields.append((f.name, plan.mirror, f.default))
            else:
                fields.append((f.name, plan.mirror))
            if plan.conv is not None:
                plans[f.name] = plan
            if f.encode_name != f.name:
                rename[f.name] = f.encode_name
        if not plans:
            self.structs[cls] = _Plan(cls)
            return self.structs[cls]
        mirror_cls = msgspec.defstruct(
            f"Mirror{cls.__name__}", fields, kw_only=True, frozen=True, tag=config.tag,
            tag_field=config.tag_field, forbid_unknown_fields=config.forbid_unknown_fields,
            array_like=config.array_like, rename=rename or None, module=__name__)
        # One generated function per Struct: ``cls(a=m.a, b=conv_b(m.b), ...)`` (the field
        # names are the Struct's own identifiers); twice as fast as a generic loop. Its check
        # tests the fields of one pattern together against the names already seen (one
        # C-level ``issuperset``), and calls the checks of the other fields.
        args = ", ".join(f"{f}=_c_{f}(m.{f})" if f in plans else f"{f}=m.{f}"
                         for f in cls.__struct_fields__)
        namespace: dict[str, Any] = {"_cls": cls}
        groups: dict[int, list[str]] = {}
        lines: list[str] = []
        for name, plan in plans.items():
            namespace[f"_c_{name}"] = plan.conv
            if plan.pattern is not None:
                namespace[f"_ok{id(plan.pattern)}"] = plan.pattern.ok
                namespace[f"_many{id(plan.pattern)}"] = plan.pattern.many
                groups.setdefault(id(plan.pattern), []).append(name)
            else:
                namespace[f"_k_{name}"] = plan.check
                lines.append(f"    _k_{name}(m.{name})")
        for key, names in groups.items():
            values = "(" + "".join(f"m.{f}, " for f in names) + ")"
            lines.insert(0, f"    if not _ok{key}.issuperset({values}):\n"
                            f"        _many{key}({values})")
        exec(f"def struct_conv(m):\n    return _cls({args})\n"
             f"def struct_check(m):\n" + "\n".join(lines) + "\n", namespace)
        self.structs[cls] = _Plan(mirror_cls, namespace["struct_conv"], False,
                                  check=namespace["struct_check"])
        return self.structs[cls]


_MIRROR: Final = _Mirror()


@functools.cache
def fast_decoder(cls: type[ev.Event]) -> Callable[[bytes], ev.Event]:
    """A decoder of one event type that accepts and returns exactly what
    :func:`dalog.codec.decoder_for` does (same errors too), about 2.5x faster on events
    with name-keyed maps."""
    real = codec.decoder_for(cls).decode
    mirror, conv, _, _, _, _ = _MIRROR.struct(cls)
    if conv is None:
        return real
    fast = msgspec.json.Decoder(mirror).decode

    def decode(data: bytes) -> ev.Event:
        try:
            event: ev.Event = conv(fast(data))
        except Exception:  # a pattern mismatch, msgspec's error, or a bug of the fast path:
            event = real(data)  # the validating decoder decides, with msgspec's own message
        return event

    return decode


@functools.cache
def _pattern_validator(cls: type[ev.Event]) -> Callable[[bytes], object]:
    """A check of one event type's message: raises exactly when (and as)
    :func:`dalog.codec.decoder_for` does, like :func:`fast_decoder`, but builds nothing
    (the mirror's values are checked and dropped); learns the names that match."""
    real = codec.decoder_for(cls).decode
    plan = _MIRROR.struct(cls)
    check = plan.check
    if check is None:
        return real
    fast = msgspec.json.Decoder(plan.mirror).decode

    def validate(data: bytes) -> object:
        try:
            check(fast(data))
        except Exception:  # as in fast_decoder: the validating decoder decides
            real(data)
        return None

    return validate


# The writer validates every message, so its check must cost little next to the encoding.
# The check above still calls Python per map and per name; a *known-names* decoder does it
# all in msgspec: each pattern-constrained string becomes a Literal of the names that have
# already matched that pattern (the sets of _Pattern, which only grow), and every Struct a
# gc=False copy (nothing of a decoded message is kept, and untracked objects are cheaper).
# It accepts only what the real decoder accepts (a known name matched the pattern, and all
# other constraints are the same); what it rejects (a new name, or an invalid message) goes
# to the check above, which learns the new names; the decoder is then rebuilt, at most once
# per _REBUILD_EVERY rejections, so a stream of ever-new names (fuzzing) stays cheap.

_REBUILD_EVERY: Final = 64
_KEYED_LIMIT: Final = 64  # names up to which a name-keyed map decodes as a Struct


class _NotLiteral(Exception):
    """Internal: a type the known-names decoder cannot mirror (the check path is used)."""


class _KnownNames:
    """Builds the mirror types of the known-names decoder from a snapshot of the names."""

    def __init__(self) -> None:
        self.structs: dict[type[msgspec.Struct], Any] = {}

    def names(self, tp: Any) -> tuple[str, ...] | None:
        """The known names of a pattern-constrained string type; None for another type."""
        if get_origin(tp) is not Annotated:
            return None
        base, *metas = get_args(tp)
        patterns = tuple(m.pattern for m in metas
                         if isinstance(m, msgspec.Meta) and m.pattern is not None)
        if not patterns:
            return None
        limit = min((m.max_length for m in metas
                     if isinstance(m, msgspec.Meta) and m.max_length is not None),
                    default=None)
        if base is not str or any(
                not isinstance(m, msgspec.Meta) or _without_pattern(m, "max_length") is not None
                for m in metas):
            raise _NotLiteral(tp)  # other constraints on a name: not in dalog
        pattern = _MIRROR.patterns.get(patterns)
        if pattern is None or not pattern.ok:
            raise _NotLiteral(tp)  # no name known yet
        # first seen first: msgspec matches a key fastest when it is the next field
        names = tuple(n for n in pattern.order if limit is None or len(n) <= limit)
        if not names:
            raise _NotLiteral(tp)
        return names

    def relax(self, tp: Any) -> Any:
        origin, args = get_origin(tp), get_args(tp)
        names = self.names(tp)
        if names is not None:
            return Literal[names]
        if origin is Annotated:
            return Annotated[(self.relax(args[0]), *args[1:])]
        if origin is typing.Union or origin is types.UnionType:
            return functools.reduce(operator.or_, (self.relax(a) for a in args))
        if origin is dict:
            keys = self.names(args[0])
            if keys is not None and len(keys) <= _KEYED_LIMIT:
                # a map keyed by names: a Struct with an optional field per known name
                # decodes faster than a dict, and accepts the same objects
                value = self.relax(args[1])
                return msgspec.defstruct(
                    "KnownKeys", [(f"k{i}", value, None) for i in range(len(keys))],
                    rename={f"k{i}": k for i, k in enumerate(keys)},
                    forbid_unknown_fields=True, gc=False, module=__name__)
        if origin in (dict, tuple, list, set, frozenset):
            return types.GenericAlias(origin, tuple(a if a is Ellipsis else self.relax(a)
                                                    for a in args))
        if isinstance(tp, type) and issubclass(tp, msgspec.Struct):
            return self.struct(tp)
        return tp

    def struct(self, cls: type[msgspec.Struct]) -> Any:
        known = self.structs.get(cls)
        if known is not None:
            return known
        config = cls.__struct_config__
        fields: list[tuple[str, Any] | tuple[str, Any, Any]] = []
        rename: dict[str, str] = {}
        for f in msgspec.structs.fields(cls):
            tp = self.relax(f.type)
            if f.default_factory is not msgspec.NODEFAULT:
                fields.append((f.name, tp, msgspec.field(default_factory=f.default_factory)))
            elif f.default is not msgspec.NODEFAULT:
                fields.append((f.name, tp, f.default))
            else:
                fields.append((f.name, tp))
            if f.encode_name != f.name:
                rename[f.name] = f.encode_name
        mirror = self.structs[cls] = msgspec.defstruct(
            f"Known{cls.__name__}", fields, kw_only=True, tag=config.tag,
            tag_field=config.tag_field, forbid_unknown_fields=config.forbid_unknown_fields,
            array_like=config.array_like, rename=rename or None, gc=False, module=__name__)
        return mirror


def _known_names_decoder(cls: type[ev.Event]) -> Callable[[bytes], object] | None:
    try:
        decoder = msgspec.json.Decoder(_KnownNames().struct(cls))
    except (_NotLiteral, TypeError):  # TypeError: a union msgspec cannot decode
        return None
    return decoder.decode


def _names_known() -> int:
    return sum(len(p.ok) for p in _MIRROR.patterns.values())


class _Validator:
    """The writer's check of one event type's messages (see the comment above): calling it
    raises exactly when (and as) :func:`dalog.codec.decoder_for` does, and builds nothing.
    ``known`` is the known-names decoder (None until built); whatever it accepts is valid."""

    def __init__(self, cls: type[ev.Event]) -> None:
        self.cls = cls
        self.checked = _pattern_validator(cls)
        self.known: Callable[[bytes], object] | None = None
        self.names = -1  # _names_known() when ``known`` was built
        self.rejected = 0  # rejections by ``known`` since

    def __call__(self, data: bytes) -> None:
        known = self.known
        if known is not None:
            try:
                known(data)
                return
            except Exception:  # a new name, or an invalid message: the check path decides
                pass
        self.checked(data)  # raises if invalid
        self.rejected += 1
        if (self.rejected >= _REBUILD_EVERY or known is None) and _names_known() != self.names:
            self.names, self.rejected = _names_known(), 0
            self.known = _known_names_decoder(self.cls)


@functools.cache
def fast_validator(cls: type[ev.Event]) -> _Validator:
    """What the writer checks each message of type ``cls`` with: raises exactly when (and
    as) :func:`dalog.codec.decoder_for` does, builds nothing, and costs about a third of
    the validating decoder."""
    return _Validator(cls)


# ------------------------------------------------------------------------------ writing


def _name_of(target: object) -> str:
    if isinstance(target, str | os.PathLike):
        return os.fspath(target)
    name = getattr(target, "name", None)
    return name if isinstance(name, str) else "<stream>"


def _session_metadata(event: ev.SessionStart) -> dict[str, str]:
    """The string map of the ``dalog.session`` metadata record."""
    return {
        "learner": event.learner,
        "participant": event.participant,
        "seed": str(event.seed),
        "rng": event.rng,
        "experiment": event.experiment,
        "operator": event.operator,
        "lexicon": event.lexicon,
        "world": event.world.name,
        "dalog_version": event.dalog_version,
        "schema_version": str(event.schema_version),
        "params": msgspec.json.encode(event.params, order="sorted").decode(),
        "metadata": msgspec.json.encode(event.metadata, order="sorted").decode(),
    }


MAGIC: Final = b"\x89MCAP0\r\n"
_OP_HEADER: Final = 0x01
_OP_FOOTER: Final = 0x02
_OP_SCHEMA: Final = 0x03
_OP_CHANNEL: Final = 0x04
_OP_MESSAGE: Final = 0x05
_OP_CHUNK: Final = 0x06
_OP_MESSAGE_INDEX: Final = 0x07
_OP_CHUNK_INDEX: Final = 0x08
_OP_ATTACHMENT_INDEX: Final = 0x0A
_OP_STATISTICS: Final = 0x0B
_OP_METADATA: Final = 0x0C
_OP_METADATA_INDEX: Final = 0x0D
_OP_SUMMARY_OFFSET: Final = 0x0E
_OP_DATA_END: Final = 0x0F
_FOOTER_RECORD: Final = 9 + 20

_PACK_RECORD: Final = struct.Struct("<BQ").pack  # opcode, length of the body
# opcode, length, channel id, sequence, log time, publish time: a message record's head
_PACK_MESSAGE: Final = struct.Struct("<BQHIQQ").pack
_PACK_ID_U64: Final = struct.Struct("<HQ").pack  # an entry of a map from channel id to u64
_ZSTD: Final = struct.pack("<I", 4) + b"zstd"  # the compression string of the chunks


def _mcap_string(value: str) -> bytes:
    data = value.encode()
    return struct.pack("<I", len(data)) + data


def _mcap_map(values: dict[str, str]) -> bytes:
    body = b"".join(_mcap_string(k) + _mcap_string(v) for k, v in values.items())
    return struct.pack("<I", len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return _PACK_RECORD(opcode, len(body)) + body


def _compress_chunk(data: bytearray) -> tuple[bytes, int]:
    """The zstd frame of a chunk's records (as ``zstandard.compress``, level 3, content size
    in the frame) and their CRC. Both release the GIL: this runs on the worker thread."""
    return zstandard.ZstdCompressor(level=3).compress(data), zlib.crc32(data)


_POOL: ThreadPoolExecutor | None = None
_POOL_PID = 0


def _submit(fn: Callable[[bytearray], tuple[bytes, int]], data: bytearray
            ) -> Future[tuple[bytes, int]] | None:
    """Run ``fn(data)`` on the one worker thread of this process (a new one after a fork);
    None if it cannot take work (interpreter shutting down): the caller runs it."""
    global _POOL, _POOL_PID
    if _POOL is None or os.getpid() != _POOL_PID:
        _POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="dalog-zstd")
        _POOL_PID = os.getpid()
    try:
        return _POOL.submit(fn, data)
    except RuntimeError:
        return None


class _BulkWriter:
    """The writer of bulk files: the very bytes that mcap's ``Writer(stream,
    chunk_size=chunk_size, compression=CompressionType.ZSTD, index_types=IndexType.ALL)``
    writes for the same calls (``start``, ``register_schema``, ``register_channel``,
    ``add_message``, ``add_metadata``, ``finish``), built with :mod:`struct` into one
    bytearray per chunk instead of a record object and a BytesIO per field, and each chunk
    compressed on a worker thread while the next one is built.

    As mcap's: a chunk is finished once its uncompressed records exceed ``chunk_size`` (a
    chunk holds at least one message; schema and channel records wait for the next message);
    each chunk is followed by one message index per channel in the order of their first
    message in it; its CRC is of the uncompressed records; the data section CRC is 0 (not
    computed); the summary repeats the schemas and channels, then the statistics, the chunk
    indexes, an empty attachment index group, the metadata indexes, and one summary offset
    per group; the footer's CRC covers the summary and the footer up to the CRC. Offsets
    count from the stream position at the start. tests/test_mcap_bulk_writer.py compares
    the two byte for byte.
    """

    def __init__(self, stream: IO[bytes], chunk_size: int, profile: str, library: str) -> None:
        self._buffered: io.BufferedWriter | None = None
        if isinstance(stream, io.RawIOBase):  # as mcap: a raw stream may write partially
            self._buffered = io.BufferedWriter(stream)
            stream = cast(IO[bytes], self._buffered)
        self._stream = stream
        try:
            self._pos = stream.tell()
        except (OSError, AttributeError):  # a pipe: offsets from where it is written
            self._pos = 0
        self.chunk_size = chunk_size
        self._pending: list[tuple[int, dict[int, list[int]], Future[tuple[bytes, int]]]] = []
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._channel_counts: dict[int, int] = {}
        self._message_count = 0
        self._start_time = 0
        self._end_time = 0
        # the chunk being built: its records, and per channel the log time and the offset
        # in the chunk of each message (its message index, flat). RecordingWriter.write
        # appends its messages to them itself, as add_message does, and then calls
        # finish_chunk once the chunk is over chunk_size.
        self.chunk = bytearray()
        self.index: dict[int, list[int]] = {}
        self._write(MAGIC)
        self._write(_record(_OP_HEADER, _mcap_string(profile) + _mcap_string(library)))

    def _write(self, data: bytes) -> None:
        self._stream.write(data)
        self._pos += len(data)

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema_id = len(self._schemas) + 1
        record = _record(_OP_SCHEMA, struct.pack("<H", schema_id) + _mcap_string(name)
                         + _mcap_string(encoding) + struct.pack("<I", len(data)) + data)
        self._schemas.append(record)
        self._add_record(record)
        return schema_id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        channel_id = len(self._channels) + 1
        record = _record(_OP_CHANNEL, struct.pack("<HH", channel_id, schema_id)
                         + _mcap_string(topic) + _mcap_string(message_encoding)
                         + _mcap_map({}))
        self._channels.append(record)
        self._add_record(record)
        return channel_id

    def _add_record(self, record: bytes) -> None:
        self.chunk += record
        if len(self.chunk) > self.chunk_size:
            self.finish_chunk()

    def add_message(self, channel_id: int, log_time: int, data: bytes, sequence: int) -> None:
        """A message with publish time = log time (the caller checked the field ranges)."""
        chunk = self.chunk
        try:
            entries = self.index[channel_id]
        except KeyError:
            entries = self.index[channel_id] = []
        entries.append(log_time)
        entries.append(len(chunk))
        chunk += _PACK_MESSAGE(_OP_MESSAGE, 22 + len(data), channel_id, sequence, log_time,
                               log_time)
        chunk += data
        if len(chunk) > self.chunk_size:
            self.finish_chunk()

    def add_metadata(self, name: str, values: dict[str, str]) -> None:
        """A metadata record, written at once (after the chunks closed so far) and
        indexed."""
        self._drain()
        record = _record(_OP_METADATA, _mcap_string(name) + _mcap_map(values))
        offset = self._pos
        self._write(record)
        self._metadata_indexes.append(_record(
            _OP_METADATA_INDEX, struct.pack("<QQ", offset, len(record)) + _mcap_string(name)))

    def finish_chunk(self, *, last: bool = False) -> None:
        """Close the chunk being built (if it has a message): compressed on the worker
        thread while the next one is built, written when that one is closed (``last``:
        compressed here and written at once, after the one before)."""
        index = self.index
        if not index:
            return
        data = self.chunk
        self.chunk = bytearray()
        self.index = {}
        job = None if last else _submit(_compress_chunk, data)
        if job is None:
            job = Future()
            job.set_result(_compress_chunk(data))
        self._pending.append((len(data), index, job))
        self._drain(keep=0 if last else 1)

    def _drain(self, keep: int = 0) -> None:
        """Write the chunks being compressed, oldest first, but the last ``keep``. A chunk
        stays pending until written: a KeyboardInterrupt while waiting loses nothing."""
        pending = self._pending
        while len(pending) > keep:
            size, index, job = pending[0]
            result = job.result()
            del pending[0]
            self._write_chunk(size, index, result)

    def _write_chunk(self, size: int, index: dict[int, list[int]],
                     compressed_crc: tuple[bytes, int]) -> None:
        """The chunk record, its message indexes, and its chunk index for the summary."""
        compressed, crc = compressed_crc
        start = min(min(entries[0::2]) for entries in index.values())
        end = max(max(entries[0::2]) for entries in index.values())
        head = (struct.pack("<QQQI", start, end, size, crc) + _ZSTD
                + struct.pack("<Q", len(compressed)))
        chunk_start = self._pos
        chunk_length = 9 + len(head) + len(compressed)
        self._write(_PACK_RECORD(_OP_CHUNK, len(head) + len(compressed)) + head + compressed)
        indexes_start = self._pos
        records: list[bytes] = []
        offsets: list[bytes] = []
        length = count = 0
        counts = self._channel_counts
        for channel_id, entries in index.items():
            n = len(entries)
            record = (struct.pack("<BQHI", _OP_MESSAGE_INDEX, 6 + 8 * n, channel_id, 8 * n)
                      + struct.pack(f"<{n}Q", *entries))
            offsets.append(_PACK_ID_U64(channel_id, indexes_start + length))
            records.append(record)
            length += len(record)
            counts[channel_id] = counts.get(channel_id, 0) + n // 2
            count += n // 2
        self._write(b"".join(records))
        offset_map = b"".join(offsets)
        self._chunk_indexes.append(_record(_OP_CHUNK_INDEX, struct.pack(
            "<QQQQI", start, end, chunk_start, chunk_length, len(offset_map)) + offset_map
            + struct.pack("<Q", length) + _ZSTD + struct.pack("<QQ", len(compressed), size)))
        self._start_time = start if self._message_count == 0 else min(self._start_time, start)
        self._end_time = max(self._end_time, end)
        self._message_count += count

    def finish(self) -> None:
        """The last chunk, the data end, the summary, its offsets, the footer; flushed."""
        self.finish_chunk(last=True)
        self._drain()
        self._write(_record(_OP_DATA_END, struct.pack("<I", 0)))
        counts = b"".join(_PACK_ID_U64(c, n) for c, n in self._channel_counts.items())
        statistics = _record(_OP_STATISTICS, struct.pack(
            "<QHIIIIQQI", self._message_count, len(self._schemas), len(self._channels), 0,
            len(self._metadata_indexes), len(self._chunk_indexes), self._start_time,
            self._end_time, len(counts)) + counts)
        summary_start = self._pos
        summary = bytearray()
        offsets: list[bytes] = []
        for opcode, records in ((_OP_SCHEMA, self._schemas), (_OP_CHANNEL, self._channels),
                                (_OP_STATISTICS, [statistics]),
                                (_OP_CHUNK_INDEX, self._chunk_indexes),
                                (_OP_ATTACHMENT_INDEX, []),
                                (_OP_METADATA_INDEX, self._metadata_indexes)):
            group = b"".join(records)
            offsets.append(_record(_OP_SUMMARY_OFFSET, struct.pack(
                "<BQQ", opcode, summary_start + len(summary), len(group))))
            summary += group
        summary_offset_start = summary_start + len(summary)
        summary += b"".join(offsets)
        footer = struct.pack("<BQQQ", _OP_FOOTER, 20, summary_start, summary_offset_start)
        self._write(bytes(summary))
        self._write(footer + struct.pack("<I", zlib.crc32(footer, zlib.crc32(summary))))
        self._write(MAGIC)
        self._stream.flush()
        if self._buffered is not None:
            self._buffered.detach()  # the caller's stream stays open


_ENCODE: Final = codec.encode
_SESSION_START: Final = ev.SessionStart
_get_ident: Final = threading.get_ident


class RecordingWriter:
    """Writes events to a new MCAP recording (see the module doc for the layout and modes).

    ``target`` is a path (created; an existing file is an :class:`OutputExistsError` unless
    ``overwrite``) or a binary stream (left open on close). Every event is validated against
    its schema before it is written (``validate=False`` skips this, for trusted producers
    only): a file that dalog cannot read back is never written.
    """

    def __init__(
        self,
        target: Target,
        *,
        mode: Mode,
        fsync: bool = False,
        overwrite: bool = False,
        validate: bool = True,
    ) -> None:
        if mode not in ("durable", "bulk"):
            raise ParameterError(f"unknown recording mode {mode!r} (durable or bulk)")
        self.name = _name_of(target)
        self.mode: Final[Mode] = mode
        self._fsync = fsync
        self._validate = validate
        self._closed = False
        self._kinds: dict[type[ev.Event], tuple[int, _Validator]] = {}
        # for write()'s fast path: channel id, known-names decoder, the bulk writer
        self._fast: dict[type[ev.Event], tuple[int, Callable[[bytes], object],
                                               _BulkWriter]] = {}
        self._last_seq = -1
        self.messages_written = 0
        self._mcap: Writer | None = None
        self._bulk: _BulkWriter | None = None
        if isinstance(target, str | os.PathLike):
            try:
                stream: IO[bytes] = open(target, "wb" if overwrite else "xb")  # noqa: SIM115
            except FileExistsError:
                raise OutputExistsError(
                    f"{self.name}: file exists; refusing to overwrite it") from None
            self._owns_stream = True
        else:
            stream = target
            self._owns_stream = False
        self._stream = stream
        self._guarded = _GUARD.acquire()
        started = False
        try:
            guarded = self._enter()
            try:
                try:
                    self._fileno = stream.fileno() if fsync else -1
                except (OSError, AttributeError):
                    raise ParameterError(
                        f"{self.name}: fsync=True needs a real file, not this stream") from None
                if mode == "durable":
                    self._mcap = Writer(stream, use_chunking=False,
                                        compression=CompressionType.NONE,
                                        index_types=IndexType.ALL)
                    self._mcap.start(profile=PROFILE, library=LIBRARY)
                    started = True
                    self._sync()
                else:
                    self._bulk = _BulkWriter(stream, BULK_CHUNK_SIZE, PROFILE, LIBRARY)
                    started = True
            finally:
                self._leave(guarded)
        except BaseException:
            if started:  # e.g. Ctrl-C while opening: leave a finished, empty recording
                self.close()
            else:
                self._closed = True
                if self._guarded:
                    _GUARD.release()
                if self._owns_stream:
                    stream.close()
            raise

    def _enter(self) -> bool:
        """Start a part that SIGINT must not split; True if it is guarded."""
        if self._guarded and threading.get_ident() == _GUARD.main_ident:
            _GUARD.depth += 1
            return True
        return False

    @staticmethod
    def _leave(guarded: bool) -> None:
        """End it; raises the KeyboardInterrupt of a SIGINT that arrived meanwhile."""
        if guarded:
            _GUARD.leave()

    def _sync(self) -> None:
        assert self._mcap is not None
        self._mcap.flush()  # type: ignore[no-untyped-call]
        if self._fsync:
            os.fsync(self._fileno)

    def _register(self, cls: type[ev.Event]) -> int:
        sink: Writer | _BulkWriter | None = self._bulk or self._mcap
        assert sink is not None
        schema_id: int = sink.register_schema(ev.schema_name(cls), SCHEMA_ENCODING,
                                              codec.schema_bytes(cls))
        channel_id: int = sink.register_channel(ev.TOPICS[cls], MESSAGE_ENCODING, schema_id)
        return channel_id

    def write(self, event: ev.Event, log_time_ns: int) -> None:
        """Append one event logged at ``log_time_ns`` (ns, 0 <= t < 2**64)."""
        # The common case of a bulk file, inline: a type already written (so registered),
        # not a SessionStart (no metadata), a valid seq and log time, and a message that
        # the known-names decoder accepts. Anything else, errors included: _write.
        fast = self._fast.get(type(event))
        if fast is not None:
            seq = event.seq
            if (type(seq) is int and seq > self._last_seq and type(log_time_ns) is int
                    and 0 <= log_time_ns < 2**64):
                channel, known, bulk = fast
                data = _ENCODE(event)
                try:
                    known(data)
                except Exception:  # a new name, or invalid: _write decides
                    pass
                else:
                    guarded = self._guarded and _get_ident() == _GUARD.main_ident
                    if guarded:
                        _GUARD.depth += 1
                    try:  # bulk.add_message, inline
                        chunk = bulk.chunk
                        try:
                            entries = bulk.index[channel]
                        except KeyError:
                            entries = bulk.index[channel] = []
                        entries.append(log_time_ns)
                        entries.append(len(chunk))
                        chunk += _PACK_MESSAGE(_OP_MESSAGE, 22 + len(data), channel,
                                               seq & 0xFFFFFFFF, log_time_ns, log_time_ns)
                        chunk += data
                        if len(chunk) > bulk.chunk_size:
                            bulk.finish_chunk()
                        self._last_seq = seq
                        self.messages_written += 1
                    finally:
                        if guarded:  # _GUARD.leave(), inline
                            depth = _GUARD.depth = _GUARD.depth - 1
                            if depth == 0 and _GUARD.pending:
                                _GUARD.pending = False
                                raise KeyboardInterrupt
                    return
        self._write(event, log_time_ns)

    def _write(self, event: ev.Event, log_time_ns: int) -> None:
        """write(), every case."""
        if self._closed:
            raise WriterClosedError(f"{self.name}: write after the recording was closed")
        cls = type(event)
        kind = self._kinds.get(cls)  # (channel id, check) of a type written before
        if kind is None:
            if cls not in ev.TOPICS:
                raise EventValidationError(
                    f"{self.name}: {cls.__name__} is not a dalog event type")
            channel, check = 0, fast_validator(cls)
        else:
            channel, check = kind
        seq = event.seq
        if type(seq) is not int:
            raise EventValidationError(f"{self.name}: seq {seq!r} is not an int")
        if seq <= self._last_seq:
            raise SeqOrderError(
                f"{self.name}: seq {seq} after seq {self._last_seq} (must strictly increase)")
        if type(log_time_ns) is not int or not 0 <= log_time_ns < 2**64:
            raise EventValidationError(
                f"{self.name}: seq {seq}: log time {log_time_ns!r} is not an int in [0, 2**64)")
        data = _ENCODE(event)
        if self._validate:
            try:
                check(data)
            except msgspec.DecodeError as exc:
                raise EventValidationError(
                    f"{self.name}: seq {seq}: {ev.schema_name(cls)} fails its schema: {exc}"
                ) from None
        guarded = self._guarded and _get_ident() == _GUARD.main_ident
        if guarded:
            _GUARD.depth += 1
        try:
            if channel == 0:
                channel = self._register(cls)
                self._kinds[cls] = (channel, check)
            bulk = self._bulk
            if bulk is not None:
                bulk.add_message(channel, log_time_ns, data, seq & 0xFFFFFFFF)
                if cls is _SESSION_START:
                    bulk.add_metadata(SESSION_METADATA,
                                      _session_metadata(cast(ev.SessionStart, event)))
            else:
                mcap = self._mcap
                assert mcap is not None
                mcap.add_message(channel, log_time_ns, data, log_time_ns, seq & 0xFFFFFFFF)
                if cls is _SESSION_START:
                    mcap.add_metadata(SESSION_METADATA,
                                      _session_metadata(cast(ev.SessionStart, event)))
                self._sync()
            self._last_seq = seq
            self.messages_written += 1
            known = check.known  # (again: it may have been rebuilt)
            if (bulk is not None and self._validate and cls is not _SESSION_START
                    and known is not None):
                self._fast[cls] = (channel, known, bulk)
        finally:
            if guarded:
                _GUARD.leave()

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Finish the file (summary, index, footer); closing again does nothing."""
        if self._closed:
            return
        self._closed = True
        self._fast.clear()
        guarded = self._enter()
        try:
            if self._bulk is not None:
                self._bulk.finish()
            elif self._mcap is not None:
                self._mcap.finish()  # type: ignore[no-untyped-call]
                # finish() does not flush a BufferedWriter that mcap wrapped around a raw
                # stream
                self._mcap.flush()  # type: ignore[no-untyped-call]
            if self._fsync:
                os.fsync(self._fileno)
        finally:
            try:
                if self._owns_stream:
                    self._stream.close()
            finally:
                if self._guarded:
                    _GUARD.release()
                self._leave(guarded)

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def write_recording(
    path: Target,
    messages: Iterable[tuple[ev.Event, int]],
    mode: Mode = "bulk",
    overwrite: bool = False,
    validate: bool = True,
) -> int:
    """Write ``(event, log_time_ns)`` pairs to a new recording; returns how many.

    ``validate=False`` is for streams whose every event is already known valid (see
    :class:`RecordingWriter`); ``seq`` order is checked either way.
    """
    with RecordingWriter(path, mode=mode, overwrite=overwrite, validate=validate) as writer:
        for event, log_time_ns in messages:
            writer.write(event, log_time_ns)
        return writer.messages_written


# ------------------------------------------------------------------------------ reading

_REC: Final = struct.Struct("<BQ").unpack_from
_MSG: Final = struct.Struct("<HIQ").unpack_from  # channel id, sequence, log time
_CHUNK: Final = struct.Struct("<QQQII").unpack_from  # start, end, size, crc, compression len
_U16: Final = struct.Struct("<H").unpack_from
_U16x2: Final = struct.Struct("<HH").unpack_from
_U32: Final = struct.Struct("<I").unpack_from
_U64: Final = struct.Struct("<Q").unpack_from


class Message(NamedTuple):
    """One message of a recording: the typed event, its topic, its log time."""

    event: ev.Event
    topic: str
    log_time_ns: int


class RawMessage(NamedTuple):
    """A message read but not decoded (see :meth:`Recording.messages_skipping`)."""

    topic: str
    log_time_ns: int
    data: bytes
    schema: str

    def decode(self) -> Message:
        """The message decoded and validated like any other; FileFormatError if it fails."""
        cls = codec.TYPES_BY_SCHEMA.get(self.schema)
        if cls is None:
            raise FileFormatError(f"topic {self.topic}: unknown schema {self.schema}")
        try:
            event = fast_decoder(cls)(self.data)
        except msgspec.DecodeError as exc:
            raise FileFormatError(f"topic {self.topic}: message fails schema {self.schema}: "
                                  f"{exc}") from None
        return Message(event, self.topic, self.log_time_ns)


class _Corrupt(Exception):
    """Internal: a malformed record; converted to FileFormatError with the file and offset."""


def _string(buf: bytes, pos: int, end: int) -> tuple[str, int]:
    if pos + 4 > end:
        raise _Corrupt("string length past the end of its record")
    (n,) = _U32(buf, pos)
    pos += 4
    if pos + n > end:
        raise _Corrupt("string past the end of its record")
    try:
        return buf[pos:pos + n].decode(), pos + n
    except UnicodeDecodeError:
        raise _Corrupt("string is not UTF-8") from None


def _string_map(buf: bytes, pos: int, end: int) -> tuple[dict[str, str], int]:
    if pos + 4 > end:
        raise _Corrupt("map length past the end of its record")
    (n,) = _U32(buf, pos)
    pos += 4
    stop = pos + n
    if stop > end:
        raise _Corrupt("map past the end of its record")
    out: dict[str, str] = {}
    while pos < stop:
        key, pos = _string(buf, pos, stop)
        out[key], pos = _string(buf, pos, stop)
    return out, stop


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if size > MAX_CHUNK_SIZE:
        raise _Corrupt(f"chunk claims {size} uncompressed bytes")
    if compression == "":
        return data
    if compression == "zstd":
        try:
            declared = zstandard.frame_content_size(data)
            if declared >= 0 and declared != size:
                raise _Corrupt(f"zstd frame holds {declared} bytes, chunk says {size}")
            out: bytes = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        except (zstandard.ZstdError, MemoryError) as exc:
            raise _Corrupt(f"zstd: {exc}") from None
        return out
    if compression == "lz4":
        if _lz4_frame is None:  # pragma: no cover
            raise _Corrupt("lz4 chunk but the lz4 module is not installed")
        try:
            lz4_out: bytes = _lz4_frame.decompress(data)
        except (RuntimeError, ValueError, MemoryError) as exc:
            raise _Corrupt(f"lz4: {exc}") from None
        return lz4_out
    raise _Corrupt(f"unsupported chunk compression {compression!r}")


class _Channel(NamedTuple):
    topic: str
    decode: Callable[[bytes], Any]
    schema: str


class Recording:
    """A recording opened for reading (the whole file is read into memory).

    ``finished``: the file ends with a footer. ``trailing_bytes``: bytes after the last
    complete record of an unfinished file (unreadable, dropped), 0 for a finished one.
    """

    def __init__(self, name: str, data: bytes) -> None:
        self.name = name
        self._buf = data
        self.size = len(data)
        self.finished, self._end, complete = self._structure()
        self.trailing_bytes = self.size - complete
        self.profile, self.library = self._header()

    def _error(self, what: str, offset: int | None = None, topic: str | None = None,
               chunk: int | None = None) -> FileFormatError:
        where = [self.name]
        if topic is not None:
            where.append(f"topic {topic}")
        if chunk is not None:
            where.append(f"chunk at byte {chunk}, record at byte {offset} of its data")
        elif offset is not None:
            where.append(f"byte {offset}")
        return FileFormatError(f"{': '.join(where)}: {what}")

    def _structure(self) -> tuple[bool, int, int]:
        """(finished, where the records before the footer end, end of the readable bytes)."""
        buf, n = self._buf, len(self._buf)
        if n == 0:
            raise self._error("empty file, not an MCAP recording")
        if buf[:8] != MAGIC:
            if n < 8 and MAGIC.startswith(buf):
                raise self._error(f"only {n} bytes, not a complete MCAP recording")
            raise self._error("not an MCAP file (bad magic)", 0)
        if (n >= 8 + 9 + _FOOTER_RECORD + 8 and buf[-8:] == MAGIC
                and _REC(buf, n - 8 - _FOOTER_RECORD) == (_OP_FOOTER, 20)):
            return True, n - 8 - _FOOTER_RECORD, n
        # Unfinished: hop over the top-level records to the last complete one.
        pos = 8
        while pos + 9 <= n:
            op, length = _REC(buf, pos)
            end = pos + 9 + length
            if end > n:
                break
            if op == _OP_FOOTER:  # a footer with no (or a damaged) magic after it
                return False, pos, end
            pos = end
        return False, pos, pos

    def _header(self) -> tuple[str, str]:
        buf = self._buf
        if self._end < 8 + 9:
            return "", ""  # an unfinished file cut within its header
        op, length = _REC(buf, 8)
        if op != _OP_HEADER:
            raise self._error(f"first record has opcode {op:#04x}, not a header", 8)
        try:
            profile, pos = _string(buf, 17, 17 + length)
            library, _ = _string(buf, pos, 17 + length)
        except _Corrupt as exc:
            raise self._error(f"bad header: {exc}", 8) from None
        return profile, library

    def _warn_unfinished(self) -> None:
        warnings.warn(
            UnfinishedRecordingWarning(
                f"{self.name}: unfinished recording (no footer); {self.trailing_bytes} "
                f"trailing bytes unreadable, every complete message is read"),
            stacklevel=3)

    def messages(self, *, warn: bool = True) -> Iterator[Message]:
        """Every message in write order (one warning first if the file is unfinished)."""
        if warn and not self.finished:
            self._warn_unfinished()
        return cast(Iterator[Message], self._messages(True))

    def messages_skipping(self, skip: Container[str], *, warn: bool = True
                          ) -> Iterator[Message | RawMessage]:
        """:meth:`messages`, but those on a topic in ``skip`` are not decoded: they come as
        :class:`RawMessage` (decode one with :meth:`RawMessage.decode`). For readers that
        need few of a topic's messages, e.g. the last Q snapshots of a long session."""
        if warn and not self.finished:
            self._warn_unfinished()
        return cast(Iterator[Message | RawMessage], self._messages(True, skip))

    def events(self, *, warn: bool = True) -> Iterator[ev.Event]:
        """Every event in write order (one warning first if the file is unfinished)."""
        if warn and not self.finished:
            self._warn_unfinished()
        return cast(Iterator[ev.Event], self._messages(False))

    def metadata(self) -> list[tuple[str, dict[str, str]]]:
        """The metadata records (name, values) in file order."""
        buf, stop, pos = self._buf, self._end, 8
        out: list[tuple[str, dict[str, str]]] = []
        while pos + 9 <= stop:
            op, length = _REC(buf, pos)
            end = pos + 9 + length
            if end > stop:
                raise self._error("record extends past the end of the data", pos)
            if op == _OP_METADATA:
                try:
                    name, p = _string(buf, pos + 9, end)
                    values, _ = _string_map(buf, p, end)
                except _Corrupt as exc:
                    raise self._error(f"bad metadata record: {exc}", pos) from None
                out.append((name, values))
            elif op == _OP_DATA_END:
                break
            pos = end
        return out

    # ---- record parsing

    def _schema(self, schemas: dict[int, str], buf: bytes, body: int, end: int) -> None:
        if body + 2 > end:
            raise _Corrupt("schema record too short")
        (sid,) = _U16(buf, body)
        name, pos = _string(buf, body + 2, end)
        encoding, pos = _string(buf, pos, end)
        if sid == 0:
            raise _Corrupt("schema id 0")
        if encoding != SCHEMA_ENCODING:
            raise _Corrupt(f"schema {name!r} has encoding {encoding!r}, not {SCHEMA_ENCODING}")
        if schemas.get(sid, name) != name:
            raise _Corrupt(f"schema id {sid} redefined")
        schemas[sid] = name

    def _channel(self, schemas: dict[int, str], channels: dict[int, _Channel], buf: bytes,
                 body: int, end: int, at: int, chunk: int | None) -> None:
        if body + 4 > end:
            raise _Corrupt("channel record too short")
        cid, sid = _U16x2(buf, body)
        topic, pos = _string(buf, body + 4, end)
        encoding, pos = _string(buf, pos, end)
        _string_map(buf, pos, end)
        schema = schemas.get(sid)
        if schema is None:
            raise self._error(f"channel {cid} has no known schema (id {sid})", at, topic, chunk)
        cls = codec.TYPES_BY_SCHEMA.get(schema)
        if cls is None:
            raise self._error(f"unknown schema {schema!r}", at, topic, chunk)
        decode = fast_decoder(cls)
        if ev.TOPICS[cls] != topic:
            v1 = upcast.decoder_v1(cls) if upcast.is_v1_topic(cls, topic) else None
            if v1 is None:
                raise self._error(f"schema {schema} belongs on topic {ev.TOPICS[cls]}", at,
                                  topic, chunk)
            decode = v1
        if encoding != MESSAGE_ENCODING:
            raise self._error(f"message encoding {encoding!r}, not {MESSAGE_ENCODING}", at,
                              topic, chunk)
        known = channels.get(cid)
        if known is not None and (known.topic, known.schema) != (topic, schema):
            raise self._error(f"channel id {cid} redefined", at, topic, chunk)
        channels[cid] = _Channel(topic, decode, schema)

    def _chunk_data(self, buf: bytes, body: int, end: int) -> bytes:
        if body + 32 > end:
            raise _Corrupt("chunk record too short")
        _start, _stop, size, crc, clen = _CHUNK(buf, body)
        pos = body + 32
        if pos + clen + 8 > end:
            raise _Corrupt("chunk header past the end of its record")
        try:
            compression = buf[pos:pos + clen].decode()
        except UnicodeDecodeError:
            raise _Corrupt("chunk compression is not UTF-8") from None
        pos += clen
        (rlen,) = _U64(buf, pos)
        pos += 8
        if pos + rlen > end:
            raise _Corrupt("chunk data past the end of its record")
        data = _decompress(compression, buf[pos:pos + rlen], size)
        if len(data) != size:
            raise _Corrupt(f"chunk holds {len(data)} bytes, its header says {size}")
        if crc != 0 and zlib.crc32(data) != crc:
            raise _Corrupt("chunk CRC mismatch")
        return data

    def _messages(self, full: bool, skip: Container[str] = ()
                  ) -> Iterator[Message | ev.Event | RawMessage]:
        """Messages (``full``) or just their events, in file order; messages on a topic in
        ``skip`` come undecoded, as :class:`RawMessage` (and outside the seq check)."""
        buf, stop, pos = self._buf, self._end, 8
        schemas: dict[int, str] = {}
        channels: dict[int, _Channel] = {}
        last_seq = -1
        # hot loop: locals instead of globals
        rec, unpack_msg, op_message, op_chunk = _REC, _MSG, _OP_MESSAGE, _OP_CHUNK
        decode_error = msgspec.DecodeError

        def message(data: bytes, body: int, end: int, at: int, chunk: int | None
                    ) -> Message | ev.Event | RawMessage:
            """One message record (top level or in a chunk at byte ``chunk``)."""
            nonlocal last_seq
            if end - body < 22:
                raise self._error("message record too short", at, chunk=chunk)
            cid, _, log_time = unpack_msg(data, body)
            ch = channels.get(cid)
            if ch is None:
                raise self._error(f"message on undefined channel {cid}", at, chunk=chunk)
            topic, decode, schema = ch
            if topic in skip:
                return RawMessage(topic, log_time, data[body + 22:end], schema)
            try:
                event = decode(data[body + 22:end])
            except decode_error as exc:
                raise self._error(f"message fails schema {schema}: {exc}", at, topic,
                                  chunk) from None
            seq = event.seq
            if seq <= last_seq:
                raise self._error(f"seq {seq} after seq {last_seq}", at, topic, chunk)
            last_seq = seq
            return Message(event, topic, log_time) if full else event

        while pos + 9 <= stop:
            op, length = rec(buf, pos)
            body = pos + 9
            end = body + length
            if end > stop:
                raise self._error("record extends past the end of the data", pos)
            if op == op_message:
                yield message(buf, body, end, pos, None)
            elif op == op_chunk:
                try:
                    data = self._chunk_data(buf, body, end)
                except _Corrupt as exc:
                    raise self._error(f"bad chunk: {exc}", pos) from None
                ipos, istop = 0, len(data)
                while ipos < istop:
                    if ipos + 9 > istop:
                        raise self._error("truncated record in chunk", ipos, chunk=pos)
                    iop, ilength = rec(data, ipos)
                    ibody = ipos + 9
                    iend = ibody + ilength
                    if iend > istop:
                        raise self._error("record extends past its chunk", ipos, chunk=pos)
                    if iop == op_message:
                        yield message(data, ibody, iend, ipos, pos)
                    elif iop == _OP_SCHEMA:
                        try:
                            self._schema(schemas, data, ibody, iend)
                        except _Corrupt as exc:
                            raise self._error(f"bad schema: {exc}", ipos, chunk=pos) from None
                    elif iop == _OP_CHANNEL:
                        try:
                            self._channel(schemas, channels, data, ibody, iend, ipos, pos)
                        except _Corrupt as exc:
                            raise self._error(f"bad channel: {exc}", ipos, chunk=pos) from None
                    ipos = iend
            elif op == _OP_SCHEMA:
                try:
                    self._schema(schemas, buf, body, end)
                except _Corrupt as exc:
                    raise self._error(f"bad schema: {exc}", pos) from None
            elif op == _OP_CHANNEL:
                try:
                    self._channel(schemas, channels, buf, body, end, pos, None)
                except _Corrupt as exc:
                    raise self._error(f"bad channel: {exc}", pos) from None
            elif op == _OP_DATA_END:
                return
            pos = end


def _read_all(source: Source) -> bytes:
    if isinstance(source, str | os.PathLike):
        return Path(source).read_bytes()
    return source.read()


def open_recording(source: Source) -> Recording:
    """Open a recording (a path or a binary stream) and check its structure."""
    name = _name_of(source)
    try:
        data = _read_all(source)
    except OSError as exc:
        raise FileFormatError(f"{name}: cannot read: {exc.strerror or exc}") from None
    return Recording(name, data)


def read_messages(source: Source) -> Iterator[Message]:
    """Every message of a recording in write order (warns once if it is unfinished)."""
    return open_recording(source).messages()


def read_events(source: Source) -> Iterator[ev.Event]:
    """Every event of a recording in write order (warns once if it is unfinished)."""
    return open_recording(source).events()


def session_start(source: Source) -> ev.SessionStart:
    """The SessionStart that opens a recording (FileFormatError if the first event is not)."""
    recording = open_recording(source)
    first = next(recording.messages(warn=False), None)
    if first is None:
        raise FileFormatError(f"{recording.name}: no events, so no session start")
    if not isinstance(first.event, ev.SessionStart):
        raise FileFormatError(
            f"{recording.name}: topic {first.topic}: first event is "
            f"{ev.kind_of(type(first.event))}, not a session start")
    return first.event


# ------------------------------------------------------------------------------ recovery


@dataclass(frozen=True)
class RecoverReport:
    """What :func:`recover` did."""

    src: Path
    dst: Path
    messages: int
    trailing_bytes: int
    was_finished: bool


def recover(src: str | os.PathLike[str], dst: str | os.PathLike[str], *,
            overwrite: bool = False) -> RecoverReport:
    """Write a finished, indexed (bulk) copy of every complete message of ``src`` to ``dst``.

    Never writes over ``src`` (same path or same file); an existing ``dst`` is refused unless
    ``overwrite``. Nothing is written to ``dst`` if ``src`` has any error: the copy goes to a
    temporary file next to ``dst`` that is renamed when complete.
    """
    src_path, dst_path = Path(src), Path(dst)
    if dst_path.exists() or dst_path.is_symlink():
        try:
            same = os.path.samefile(src_path, dst_path)
        except OSError:
            same = False
        if same or src_path.absolute() == dst_path.absolute():
            raise OutputExistsError(f"{dst_path}: is the input {src_path}; refusing to write "
                                    "over it")
        if not overwrite:
            raise OutputExistsError(f"{dst_path}: file exists; refusing to overwrite it")
    recording = open_recording(src_path)
    tmp = dst_path.with_name(f".{dst_path.name}.{secrets.token_hex(6)}.part")
    try:
        with open(tmp, "xb") as stream:
            with RecordingWriter(stream, mode="bulk", validate=False) as writer:
                for message in recording.messages(warn=False):
                    writer.write(message.event, message.log_time_ns)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, dst_path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return RecoverReport(src=src_path, dst=dst_path, messages=writer.messages_written,
                         trailing_bytes=recording.trailing_bytes,
                         was_finished=recording.finished)
