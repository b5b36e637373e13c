"""The kernels' memory layout: parameter sets in lanes of :data:`LANES`, lanes outermost.

A kernel keeps every state array as ``(lanes, ..., LANES)``: the sets of one lane are
the last, contiguous axis (the compiled loops vectorise over it) and the whole state of
a lane (about 1.2 kB a set) is one contiguous block, so that a lane stays in a core's L2
cache while the kernel steps it through every turn of a segment, and rows of different
lanes never compete for the same cache sets. The last lane is padded with copies of
the block's first set; padded sets are computed and dropped.
"""

from __future__ import annotations

from typing import Any, Final

import numpy as np
import numpy.typing as npt

#: Sets per lane: 256 sets of state (about 300 kB) fit the L2 cache of a core with
#: room for the row being written; the loop over a lane's sets is long enough that the
#: per-turn work outside it (a few dozen ns) stays below 0.2 ns a set.
LANES: Final = 256


def lane_count(size: int, lanes: int = LANES) -> int:
    """Lanes that hold ``size`` sets."""
    return max(1, -(-size // lanes))


def to_lanes(x: npt.NDArray[Any], lanes: int = LANES) -> npt.NDArray[Any]:
    """Per-set values ``(P,)`` as ``(lane_count(P), lanes)``, padded with ``x[0]``."""
    c = lane_count(x.shape[0], lanes)
    out = np.empty((c, lanes), dtype=x.dtype)
    flat = out.reshape(-1)
    flat[: x.shape[0]] = x
    flat[x.shape[0]:] = x[0]
    return out


def from_lanes(x: npt.NDArray[Any], size: int) -> npt.NDArray[Any]:
    """``(lanes, ..., LANES)`` -> per set first, ``(P, ...)`` (a new contiguous array)."""
    moved = np.moveaxis(x, -1, 1)  # (C, L, ...)
    return np.ascontiguousarray(moved.reshape(-1, *x.shape[1:-1])[:size])


def filled_lanes(c: int, rows: tuple[int, ...], value: npt.NDArray[Any],
                 lanes: int = LANES) -> npt.NDArray[Any]:
    """``(c, *rows, lanes)`` with every row equal to ``value`` ``(c, lanes)``."""
    out = np.empty((c, *rows, lanes), dtype=value.dtype)
    out[...] = value.reshape(c, *(1,) * len(rows), lanes)
    return out


def per_set(x: npt.NDArray[Any], size: int) -> npt.NDArray[Any]:
    """History ``(rows, k, lanes, LANES)`` -> ``(P, rows, k)``."""
    flat = x.reshape(*x.shape[:2], x.shape[2] * x.shape[3])[..., :size]
    return np.ascontiguousarray(np.moveaxis(flat, -1, 0))
