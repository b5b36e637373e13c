"""The kernels' vectorisable ``exp`` (dalog.learners.batch.vexp) against libm's."""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt
from hypothesis import given, settings
from hypothesis import strategies as st

from dalog.learners.batch.vexp import vexp

F64 = npt.NDArray[np.float64]


@numba.njit(error_model="numpy")
def _vexp_all(x: F64, out: F64) -> None:
    for j in range(x.shape[0]):
        out[j] = vexp(x[j])


def _ours(x: F64) -> F64:
    out = np.empty_like(x)
    _vexp_all(x, out)
    return out


def _ulps(got: F64, want: F64) -> F64:
    return np.asarray(np.abs(got - want) / np.spacing(np.abs(want)), dtype=np.float64)


def test_within_one_ulp_of_libm_on_a_million_arguments_of_the_softmax_range() -> None:
    """The kernels pass (q - max) / tau <= 0; results below the normal range included."""
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-1.0, 0.0, 400_000), rng.uniform(-50.0, 0.0, 300_000),
                        rng.uniform(-745.0, 0.0, 300_000), rng.uniform(0.0, 709.0, 10_000)])
    want = np.array([math.exp(v) for v in x.tolist()])
    u = _ulps(_ours(x), want)
    assert u.max() <= 1.0
    assert (u > 0).mean() < 0.1  # most results are libm's to the bit


def test_special_arguments() -> None:
    x = np.array([0.0, -0.0, -1e-300, -5e-324, -np.inf, -745.2, -800.0, -1e300, 1.0,
                  -708.5, -740.0])
    got = _ours(x)
    assert got[:4].tolist() == [1.0, 1.0, 1.0, 1.0]  # exp(0) is exactly 1 (softmax maxima)
    assert got[4:8].tolist() == [0.0, 0.0, 0.0, 0.0]
    for v, g in zip(x[8:].tolist(), got[8:].tolist(), strict=True):
        assert abs(g - math.exp(v)) <= math.ulp(math.exp(v)), v  # subnormal results too


@settings(max_examples=500, deadline=None)
@given(st.floats(min_value=-745.0, max_value=709.0, allow_nan=False))
def test_within_one_ulp_of_libm_anywhere_in_range(v: float) -> None:
    got = float(_ours(np.array([v]))[0])
    want = math.exp(v)
    assert abs(got - want) <= math.ulp(want), (v, got, want)
