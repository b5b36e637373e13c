"""P parameter sets of one learner, as one numpy array per parameter (batch reducer)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final, Literal, get_origin

import msgspec
import numpy as np
import numpy.typing as npt

from dalog.errors import ParameterError
from dalog.events import ParamValue
from dalog.learners import get as get_learner
from dalog.learners.params import params_of

F64 = npt.NDArray[np.float64]
Bool = npt.NDArray[np.bool_]

#: The learners the batch reducer knows (each has a kernel module in this package).
LEARNERS: Final = ("switching", "stepwise")


def _fields(learner: str) -> dict[str, Any]:
    ptype = get_learner(learner).params_type
    return {f.name: f.type for f in msgspec.structs.fields(ptype)}


def _is_option(typ: Any) -> bool:
    return get_origin(typ) is Literal


@dataclass(frozen=True)
class ParamSets:
    """P parameter sets of one learner: one array of shape (P,) per parameter.

    Numbers are float64 arrays, options (``split_init``, ...) numpy string arrays. Every
    parameter of the learner must be present; each distinct value is validated as the
    scalar learner would (ParameterError naming it).
    """

    learner: str
    values: Mapping[str, npt.NDArray[Any]]

    def __post_init__(self) -> None:
        if self.learner not in LEARNERS:
            raise ParameterError(f"unknown learner '{self.learner}': the batch reducer "
                                 f"knows {', '.join(LEARNERS)}")
        fields = _fields(self.learner)
        missing = [k for k in fields if k not in self.values]
        extra = sorted(k for k in self.values if k not in fields)
        if extra:
            raise ParameterError(f"unknown parameter '{extra[0]}' for learner "
                                 f"'{self.learner}': valid names are {', '.join(fields)}")
        if missing:
            raise ParameterError(f"parameter sets of '{self.learner}' lack "
                                 f"{', '.join(missing)}")
        sizes = {np.shape(v) for v in self.values.values()}
        if len(sizes) != 1 or len(next(iter(sizes))) != 1:
            raise ParameterError("every parameter array must have the same shape (P,)")
        ptype = get_learner(self.learner).params_type
        fixed: dict[str, npt.NDArray[Any]] = {}
        for name, typ in fields.items():
            arr = np.asarray(self.values[name])
            arr = arr.astype(np.str_) if _is_option(typ) else arr.astype(np.float64)
            for v in np.unique(arr).tolist():
                params_of(ptype, {name: v})
            fixed[name] = arr
        object.__setattr__(self, "values", fixed)

    @property
    def size(self) -> int:
        """P, the number of parameter sets."""
        return int(next(iter(self.values.values())).shape[0])

    def floats(self, name: str) -> F64:
        return np.asarray(self.values[name], dtype=np.float64)

    def option_is(self, name: str, option: str) -> Bool:
        return np.asarray(self.values[name] == option, dtype=np.bool_)

    def row(self, j: int) -> dict[str, ParamValue]:
        """Parameter set ``j`` as a flat mapping (as ``SessionStart.params``)."""
        out: dict[str, ParamValue] = {}
        for k, v in self.values.items():
            x = v[j]
            out[k] = str(x) if v.dtype.kind == "U" else float(x)
        return out

    def slice(self, start: int, stop: int) -> ParamSets:
        """Parameter sets ``start`` to ``stop`` (for chunking over workers; already
        validated, so not validated again)."""
        return ParamSets.trusted(self.learner,
                                 {k: v[start:stop] for k, v in self.values.items()})

    @classmethod
    def trusted(cls, learner: str, values: Mapping[str, npt.NDArray[Any]]) -> ParamSets:
        """Parameter sets whose values the caller has validated (every name present,
        floats as float64, options as strings): no check, no copy."""
        out = object.__new__(cls)
        object.__setattr__(out, "learner", learner)
        object.__setattr__(out, "values", {
            k: np.asarray(v, dtype=np.str_ if np.asarray(v).dtype.kind == "U" else np.float64)
            for k, v in values.items()})
        return out

    @classmethod
    def from_dicts(cls, learner: str, rows: Sequence[Mapping[str, object]]) -> ParamSets:
        """One parameter set per mapping (missing names take the learner's defaults)."""
        ptype = get_learner(learner).params_type
        full = [params_of(ptype, dict(r)).to_dict() for r in rows]
        names = list(_fields(learner))
        return cls(learner, {k: np.array([r[k] for r in full]) for k in names})

    @classmethod
    def from_grid(cls, learner: str, base: Mapping[str, object],
                  grid: Mapping[str, Sequence[object]]) -> ParamSets:
        """Every combination of ``grid`` (the last name varies fastest) on ``base``.

        ``base`` (e.g. the recorded parameters) fills every name not in ``grid``.
        """
        ptype = get_learner(learner).params_type
        fields = _fields(learner)
        unknown = [k for k in grid if k not in fields]
        if unknown:
            raise ParameterError(f"learner '{learner}' has no parameter '{unknown[0]}': "
                                 f"valid names are {', '.join(fields)}")
        typed: dict[str, list[ParamValue]] = {}
        for name, vals in grid.items():
            typed[name] = [params_of(ptype, {name: v}).to_dict()[name] for v in vals]
        b = params_of(ptype, {k: v for k, v in base.items() if k not in grid}).to_dict()
        shape = tuple(len(v) for v in typed.values())
        size = math.prod(shape)
        values: dict[str, npt.NDArray[Any]] = {}
        axes = list(typed)
        for name in fields:
            if name in typed:
                ax = axes.index(name)
                arr = np.array(typed[name])
                idx = np.indices(shape).reshape(len(shape), -1)[ax] if shape else np.zeros(
                    1, np.int64)
                values[name] = arr[idx]
            else:
                values[name] = np.array([b[name]] * size)
        return cls(learner, values)
