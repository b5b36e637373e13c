"""``exp`` that a compiled loop can vectorise (the softmax of eq. (2) inside the kernels).

Why hand-written: numba lowers ``math.exp`` to a call of libm's scalar ``exp`` (this
numba/llvmlite build has no SVML), which stops LLVM from vectorising the loop around it:
4.9 ns per call against 1.2 ns for :func:`vexp` inlined in a 4-lane loop, measured by
``benchmarks/profile_sweep.py``. numpy's SIMD ``exp`` is as fast but needs its own pass
over a buffer (and a switch to object mode per turn), which is what the kernels did
before.

Method (Cody and Waite's reduction): ``x = k ln 2 + r`` with ``k`` the nearest integer to
``x / ln 2`` (found by the 1.5 * 2**52 rounding trick) and ``|r| <= ln(2) / 2``;
``exp(r)`` by its Taylor polynomial to degree 13 in Horner form with fused multiply-adds
(truncation below 2e-16 relative); ``2**k`` built from the exponent bits, in two factors
so that results in the subnormal range round once more instead of flushing to zero.
Accuracy: within one ulp of libm's ``exp`` (tests/learners/test_batch_vexp.py: a million
arguments and a property test), exact at 0 (``vexp(0.0) == 1.0``, which the kernels'
softmax relies on for the row maximum). Arguments are clamped to [-1080, 709]: below
-745.2 the result is 0, as libm's; the kernels only pass ``(q - max) / tau <= 0``.
"""

from __future__ import annotations

import math
from typing import Any, Final

from numba import types
from numba.extending import intrinsic

from dalog.learners.batch._jit import inlined


def _bitcast(to: Any, frm: Any) -> Any:
    """An intrinsic reinterpreting the bits of ``frm`` as ``to`` (no conversion)."""
    def typer(typingctx: Any, x: Any) -> Any:
        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            return builder.bitcast(args[0], context.get_value_type(to))
        return to(frm), codegen
    typer.__name__ = f"bitcast_{frm}_to_{to}"
    return intrinsic(typer)


_bits: Any = _bitcast(types.int64, types.float64)  # the IEEE bits of a float64
_float: Any = _bitcast(types.float64, types.int64)  # the float64 of IEEE bits


def _fma_typer(typingctx: Any, a: Any, b: Any, c: Any) -> Any:
    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.fma(*args)
    return types.float64(types.float64, types.float64, types.float64), codegen


#: ``fma(a, b, c)``: ``a * b + c`` rounded once (LLVM's ``llvm.fma.f64``).
fma: Any = intrinsic(_fma_typer)


_LOG2E: Final = 1.4426950408889634
_LN2_HI: Final = 0.6931471803691238  # ln 2 to 32 bits: k * _LN2_HI is exact for |k| < 2**20
_LN2_LO: Final = 1.9082149292705877e-10
_MAGIC: Final = 6755399441055744.0  # 1.5 * 2**52: adding it rounds to an integer
_C2, _C3, _C4, _C5 = (1.0 / math.factorial(k) for k in (2, 3, 4, 5))
_C6, _C7, _C8, _C9 = (1.0 / math.factorial(k) for k in (6, 7, 8, 9))
_C10, _C11, _C12, _C13 = (1.0 / math.factorial(k) for k in (10, 11, 12, 13))


@inlined
def vexp(x: float) -> float:
    """``exp(x)`` within one ulp of libm's, in straight-line code (see the module)."""
    x = min(max(x, -1080.0), 709.0)
    t = fma(x, _LOG2E, _MAGIC)
    k = t - _MAGIC
    r = fma(-k, _LN2_HI, x)
    r = fma(-k, _LN2_LO, r)
    p = fma(_C13, r, _C12)
    p = fma(p, r, _C11)
    p = fma(p, r, _C10)
    p = fma(p, r, _C9)
    p = fma(p, r, _C8)
    p = fma(p, r, _C7)
    p = fma(p, r, _C6)
    p = fma(p, r, _C5)
    p = fma(p, r, _C4)
    p = fma(p, r, _C3)
    p = fma(p, r, _C2)
    p = fma(p, r, 1.0)
    p = fma(p, r, 1.0)
    ki = _bits(t) - _bits(_MAGIC)
    k1 = ki >> 1
    k2 = ki - k1
    out: float = p * _float((k1 + 1023) << 52) * _float((k2 + 1023) << 52)
    return out
