"""Compiled loops of the batch kernels: numba, the few scalar helpers they share.

A kernel's loops run over the parameter sets of a lane (:mod:`.lanes`: the last,
contiguous axis of every state array) with the turn's rows fixed, so that LLVM vectorises
them; the exponentials of eq. (2) are :func:`.vexp.vexp`, inlined. Loops are compiled on
first use and cached next to this package (numba's ``cache=True``; a read-only install
caches in the user's cache folder).

``error_model="numpy"``: a division by zero gives inf/nan as in numpy instead of raising
(no check in the loop, so the loop vectorises); the learners' parameters exclude it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
from numba import types
from numba.extending import overload

F = TypeVar("F", bound=Callable[..., object])


def compiled(fn: F) -> F:
    """``fn`` compiled by numba (nopython, cached, no GIL held)."""
    return cast(F, numba.njit(cache=True, error_model="numpy", nogil=True)(fn))


def inlined(fn: F) -> F:
    """``fn`` compiled by numba and inlined into its callers (small helpers of a loop)."""
    return cast(F, numba.njit(cache=True, error_model="numpy", nogil=True,
                              inline="always")(fn))


def at(x: Any, j: int) -> float:
    """``x[j]`` of an array of one value per set, or ``x`` itself if it is one number
    shared by every set (compiled: the choice is made by type, outside the loop)."""
    return float(x if isinstance(x, float) else x[j])


@overload(at, inline="always")
def _at(x: Any, j: Any) -> Any:
    def shared(x: Any, j: Any) -> Any:
        return x

    def per_set(x: Any, j: Any) -> Any:
        return x[j]

    return shared if isinstance(x, types.Float) else per_set


@compiled
def diverges2(p0: float, p1: float, d: float, a: int, greedy: int) -> int:
    """1 if the own choice among two actions is not ``a``: the sampled action
    (``dalog.learners.base.sample``: the first whose cumulative probability exceeds the
    draw ``d``; rounding below it: the last non-zero one) or, ``greedy``, the argmax (ties
    to the first). Branch-free, so that a loop over sets vectorises."""
    own = (d >= p0) + (d >= p0 + p1)
    last = 1 if p1 > 0.0 else (0 if p0 > 0.0 else 1)
    own = last if own == 2 else own
    own = (1 if p1 > p0 else 0) if greedy else own
    return 1 if own != a else 0


@compiled
def diverges3(p0: float, p1: float, p2: float, d: float, a: int) -> int:
    """1 if the action sampled among three (cumulated left to right) is not ``a``."""
    c1 = p0 + p1
    own = (d >= p0) + (d >= c1) + (d >= c1 + p2)
    last = 2 if p2 > 0.0 else (1 if p1 > 0.0 else (0 if p0 > 0.0 else 2))
    own = last if own == 3 else own
    return 1 if own != a else 0
