"""The writer's check of each message: raises exactly when (and as) the validating decoder
(:func:`dalog.events.codec.decoder_for`) does, builds nothing, and costs about a third of it.

The check of :func:`dalog.mcap.decode.pattern_validator` still calls Python per map and
per name; a *known-names* decoder does it all in msgspec: each pattern-constrained string
becomes a Literal of the names that have already matched that pattern (the name sets of
the fast decoder, which only grow), and every Struct a gc=False copy (nothing of a
decoded message is kept, and untracked objects are cheaper). It accepts only what the real
decoder accepts (a known name matched the pattern, and all other constraints are the
same); what it rejects (a new name, or an invalid message) goes to the check, which
learns the new names; the decoder is then rebuilt, at most once per
:data:`REBUILD_EVERY` rejections, so a stream of ever-new names (fuzzing) stays cheap.
"""

from __future__ import annotations

import functools
import operator
import types
import typing
from collections.abc import Callable
from typing import Annotated, Any, Final, Literal, get_args, get_origin

import msgspec

from dalog import events as ev
from dalog.mcap.decode import MIRROR, pattern_validator, without_pattern

REBUILD_EVERY: Final = 64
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
                not isinstance(m, msgspec.Meta) or without_pattern(m, "max_length") is not None
                for m in metas):
            raise _NotLiteral(tp)  # other constraints on a name: not in dalog
        pattern = MIRROR.patterns.get(patterns)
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


def known_names_decoder(cls: type[ev.Event]) -> Callable[[bytes], object] | None:
    try:
        decoder = msgspec.json.Decoder(_KnownNames().struct(cls))
    except (_NotLiteral, TypeError):  # TypeError: a union msgspec cannot decode
        return None
    return decoder.decode


def _names_known() -> int:
    return sum(len(p.ok) for p in MIRROR.patterns.values())


class _Validator:
    """The writer's check of one event type's messages (see the comment above): calling it
    raises exactly when (and as) :func:`dalog.events.codec.decoder_for` does, and builds nothing.
    ``known`` is the known-names decoder (None until built); whatever it accepts is valid."""

    def __init__(self, cls: type[ev.Event]) -> None:
        self.cls = cls
        self.checked = pattern_validator(cls)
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
        if (self.rejected >= REBUILD_EVERY or known is None) and _names_known() != self.names:
            self.names, self.rejected = _names_known(), 0
            self.known = known_names_decoder(self.cls)


@functools.cache
def fast_validator(cls: type[ev.Event]) -> _Validator:
    """What the writer checks each message of type ``cls`` with: raises exactly when (and
    as) :func:`dalog.events.codec.decoder_for` does, builds nothing, and costs about a third of
    the validating decoder."""
    return _Validator(cls)
