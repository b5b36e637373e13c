"""Fast validating decoders of dalog's events (2.5x msgspec's on name-keyed maps).

msgspec checks a ``Meta(pattern=...)`` by calling ``re.Pattern.search`` on every string:
for dalog's name-keyed maps that is 70% of decoding (QSnapshot: 71k/s validated, 266k/s
without the patterns). A fast decoder decodes into a mirror of the event's types that has
every constraint but the patterns, checks the patterns with the same regexes behind a
cache of the names already seen (a session uses a few dozen), and builds the real Structs.
Whenever the fast path rejects a message, the real validating decoder decides (and gives
msgspec's own error message), so the fast path can only be faster, never more lenient.
tests/mcap/test_mcap_roundtrip.py checks that both agree on valid and on corrupted messages.
"""

from __future__ import annotations

import functools
import itertools
import operator
import re
import types
import typing
from collections.abc import Callable, Iterable
from typing import Annotated, Any, Final, NamedTuple, get_args, get_origin

import msgspec

from dalog import events as ev
from dalog.events import codec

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


def without_pattern(meta: msgspec.Meta, *also: str) -> msgspec.Meta | None:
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
        kept = [k for k in (without_pattern(m) if isinstance(m, msgspec.Meta) else m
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


MIRROR: Final = _Mirror()


@functools.cache
def fast_decoder(cls: type[ev.Event]) -> Callable[[bytes], ev.Event]:
    """A decoder of one event type that accepts and returns exactly what
    :func:`dalog.events.codec.decoder_for` does (same errors too), about 2.5x faster on events
    with name-keyed maps."""
    real = codec.decoder_for(cls).decode
    mirror, conv, _, _, _, _ = MIRROR.struct(cls)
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
def pattern_validator(cls: type[ev.Event]) -> Callable[[bytes], object]:
    """A check of one event type's message: raises exactly when (and as)
    :func:`dalog.events.codec.decoder_for` does, like :func:`fast_decoder`, but builds nothing
    (the mirror's values are checked and dropped); learns the names that match."""
    real = codec.decoder_for(cls).decode
    plan = MIRROR.struct(cls)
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
