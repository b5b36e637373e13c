"""Typed, frozen, validated parameters of the learners (defaults: docs/MODEL.md).

One msgspec Struct per learner. Constructing one validates it: a bad value raises
:class:`dalog.errors.ParameterError` naming the parameter and its allowed range or
options. ``params_from_mapping`` builds one from a mapping whose values may be strings
(``--set alpha=0.2`` on the command line) and rejects unknown names, listing the valid
ones; ``to_dict`` gives the flat ``dict[str, bool | int | float | str]`` stored in
``SessionStart.params``.

Decisions where docs/MODEL.md is silent:

* ``q_init`` may be any finite float; ``alpha`` is in (0, 1]; ``tau`` is a finite number
  > 0; the thresholds are in the open interval (0, 1). NaN and infinities are rejected.
* A float parameter accepts an int (``1`` -> ``1.0``) but not a bool.
* Missing names take their defaults, so ``params_from_mapping(name, {})`` gives defaults.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any, Literal, TypeVar, get_args, get_origin

import msgspec

from dalog.errors import ParameterError
from dalog.events import ParamValue


def _check_range(name: str, value: float, lo: float, hi: float, lo_open: bool,
                 hi_open: bool, hi_text: str | None = None) -> None:
    ok = math.isfinite(value) and (value > lo if lo_open else value >= lo)
    if ok and math.isfinite(hi):
        ok = value < hi if hi_open else value <= hi
    if not ok:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        hi_s = hi_text if hi_text is not None else f"{hi:g}"
        raise ParameterError(
            f"parameter '{name}' = {value!r} is out of range: allowed {left}{lo:g}, {hi_s}{right}"
        )


def _check_option(name: str, value: object, options: tuple[str, ...]) -> None:
    if value not in options:
        raise ParameterError(
            f"parameter '{name}' = {value!r} is not an option: allowed {', '.join(options)}"
        )


class CommonParams(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Parameters of eqs. (1) and (2), shared by both learners."""

    alpha: float = 0.1
    """Learning rate of eq. (1), in (0, 1] (paper: 0.1)."""
    tau: float = 0.16
    """Softmax temperature of eq. (2), > 0 (paper: 0.16)."""
    q_init: float = 0.0
    """Initial Q value of every action (finite)."""

    def __post_init__(self) -> None:
        _check_range("alpha", self.alpha, 0.0, 1.0, lo_open=True, hi_open=False)
        _check_range("tau", self.tau, 0.0, math.inf, lo_open=True, hi_open=True,
                     hi_text="inf")
        if not math.isfinite(self.q_init):
            raise ParameterError(
                f"parameter 'q_init' = {self.q_init!r} is out of range: allowed a finite number"
            )

    def to_dict(self) -> dict[str, ParamValue]:
        """Flat mapping name -> value, as stored in ``SessionStart.params``."""
        out: dict[str, ParamValue] = msgspec.structs.asdict(self)
        return out


class SwitchingParams(CommonParams, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Parameters of the ``switching`` learner (Experiment 1)."""

    recall_threshold: float = 0.4
    """Recall verifies the heard word when P(word | object) exceeds this, in (0, 1)."""
    memory_update: Literal["always", "memorize_only"] = "always"
    """When the memory block learns: after both processes, or only after memorize."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_range("recall_threshold", self.recall_threshold, 0.0, 1.0, True, True)
        _check_option("memory_update", self.memory_update, ("always", "memorize_only"))


class StepwiseParams(CommonParams, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Parameters of the ``stepwise`` learner (Experiment 2)."""

    split_threshold: float = 0.8
    """Scaffolding is detected when a chosen action more likely than this is punished."""
    split_init: Literal["copy", "zero"] = "copy"
    """Children of a split state start as copies of the parent's Q, or at 0.0."""
    consistency: Literal["sample", "greedy"] = "sample"
    """How the consistency belief is chosen from the memory softmax."""
    memory_update: Literal["target", "both"] = "target"
    """After the policy change: update only the memorized action, or also the other (-1)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_range("split_threshold", self.split_threshold, 0.0, 1.0, True, True)
        _check_option("split_init", self.split_init, ("copy", "zero"))
        _check_option("consistency", self.consistency, ("sample", "greedy"))
        _check_option("memory_update", self.memory_update, ("target", "both"))


P = TypeVar("P", bound=CommonParams)


def _convert(name: str, value: object, typ: Any) -> object:
    """``value`` converted to the field type ``typ`` (from a str, or checked as is)."""
    if get_origin(typ) is Literal:
        options = tuple(str(a) for a in get_args(typ))
        _check_option(name, value, options)
        return value
    if typ is float:
        if isinstance(value, bool):
            raise ParameterError(f"parameter '{name}' = {value!r} is not a number")
        if isinstance(value, int | float):
            return float(value)
        if isinstance(value, str):
            try:
                return float(value.strip())
            except ValueError:
                raise ParameterError(
                    f"parameter '{name}' = {value!r} is not a number"
                ) from None
        raise ParameterError(f"parameter '{name}' = {value!r} is not a number")
    if typ is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.strip().lower() in ("true", "false", "1", "0"):
            return value.strip().lower() in ("true", "1")
        raise ParameterError(f"parameter '{name}' = {value!r} is not a boolean (true/false)")
    if typ is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, str):
            try:
                return int(value.strip())
            except ValueError:
                pass
        raise ParameterError(f"parameter '{name}' = {value!r} is not an integer")
    if typ is str:
        if isinstance(value, str):
            return value
        raise ParameterError(f"parameter '{name}' = {value!r} is not a string")
    raise TypeError(f"unsupported parameter type {typ!r}")  # a bug in a Params class


def params_of(cls: type[P], mapping: Mapping[str, object]) -> P:
    """An instance of the params class ``cls`` from ``mapping`` (values may be strings)."""
    fields = {f.name: f.type for f in msgspec.structs.fields(cls)}
    unknown = sorted(k for k in mapping if k not in fields)
    if unknown:
        raise ParameterError(
            f"unknown parameter '{unknown[0]}' for {cls.__name__}: valid names are "
            f"{', '.join(fields)}"
        )
    values: dict[str, Any] = {k: _convert(k, v, fields[k]) for k, v in mapping.items()}
    return cls(**values)


def params_from_mapping(learner_name: str, mapping: Mapping[str, object]) -> CommonParams:
    """The parameters of learner ``learner_name`` from ``mapping`` (defaults fill gaps)."""
    from dalog.learners import get  # the registry imports this module

    return params_of(get(learner_name).params_type, mapping)


def to_dict(params: CommonParams) -> dict[str, ParamValue]:
    """Flat mapping name -> value, as stored in ``SessionStart.params``."""
    return params.to_dict()


def parse_set(items: Iterable[str]) -> dict[str, str]:
    """``["alpha=0.2", "tau=0.1"]`` -> ``{"alpha": "0.2", "tau": "0.1"}``.

    A malformed item (no ``=``, an empty name) or a name given twice raises ParameterError.
    """
    out: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ParameterError(
                f"malformed parameter setting {item!r}: expected NAME=VALUE, e.g. alpha=0.2"
            )
        if name in out:
            raise ParameterError(f"parameter '{name}' is set twice ({item!r})")
        out[name] = value.strip()
    return out
