"""sin, cos and x**y in plain arithmetic, so that a loop over designs compiles to SIMD code.

The batch integrator runs its designs in lanes (:mod:`hp_sim.integrator`): every design of a
block does the same arithmetic, and LLVM turns each loop over the lanes into vector
instructions. A call to the C library's ``sin`` or ``pow`` stops that (numba's LLVM has no
vector math library here), so the model calls these instead: range reduction, a polynomial and
the exponent put back by integer arithmetic on the float's bits, all of which vectorise.

Accuracy (``tests/unit/test_sim_lanemath.py``): within 2 ulp of the C library over the ranges
the model meets; NaN and infinities propagate (a diverged state stays non-finite).
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

#: The compile options of the model's, the integrator's and the metrics' kernels (the road's
#: recursion keeps plain rounding: it is checked bit for bit against a reference): cached on
#: disk (:mod:`hp_sim.jit_cache`), numpy's error model (a division by zero gives inf or NaN,
#: which the integrator reports, instead of an exception that would stop a SIMD loop), and
#: floating-point contraction: ``a * b + c`` may be one fused multiply-add, rounded once
#: instead of twice (no other reordering of arithmetic).
KERNEL = {"cache": True, "error_model": "numpy", "fastmath": {"contract"}}

_TWO52 = 2.0**52  # a double in [2^52, 2^53) holds the integer k as 2^52 + k in its low bits


@intrinsic
def _split(typingctx, x):
    """(m, e) with x = m 2^e, m in [1, 2), for a normal x > 0: the float's bits taken apart by
    a bit cast and integer masks and shifts. The exponent becomes a float through the bits
    of 2^52 + e (AVX2 has no int64 -> float64 conversion; this vectorises)."""
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        i64, f64 = ir.IntType(64), ir.DoubleType()
        bits = builder.bitcast(args[0], i64)
        biased = builder.lshr(bits, ir.Constant(i64, 52))
        two52 = ir.Constant(i64, 0x4330000000000000)  # the bits of 2^52
        e = builder.fsub(builder.bitcast(builder.or_(biased, two52), f64), ir.Constant(f64, _TWO52 + 1023.0))
        mantissa = builder.or_(builder.and_(bits, ir.Constant(i64, (1 << 52) - 1)), ir.Constant(i64, 1023 << 52))
        return context.make_tuple(builder, signature.return_type, (builder.bitcast(mantissa, f64), e))

    return types.UniTuple(types.float64, 2)(types.float64), codegen


@intrinsic
def _pow2(typingctx, n):
    """2**n for a whole float n in [-1022, 1023]: n + 1023 read from the bits of 2^52 + n + 1023
    and shifted into the exponent field (no float -> int conversion; this vectorises)."""
    if n != types.float64:
        return None

    def codegen(context, builder, signature, args):
        i64, f64 = ir.IntType(64), ir.DoubleType()
        biased = builder.bitcast(builder.fadd(args[0], ir.Constant(f64, _TWO52 + 1023.0)), i64)
        e = builder.and_(biased, ir.Constant(i64, 0x7FF))
        return builder.bitcast(builder.shl(e, ir.Constant(i64, 52)), f64)

    return types.float64(types.float64), codegen


_LN2_HI = 6.93147180369123816490e-01  # ln 2 in two parts (Cody-Waite): hi has 21 trailing zero bits
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.0 / math.log(2.0)
_SQRT2 = math.sqrt(2.0)
_PIO2_HI = 1.57079632673412561417e+00  # pi/2 in two parts, hi with 33 significant bits
_PIO2_LO = 6.07710050650619224932e-11
_TWO_OVER_PI = 2.0 / math.pi


@njit(**KERNEL, inline="always")
def log_(x):
    """Natural logarithm of a normal x > 0 (NaN for x <= 0 or NaN, inf for inf)."""
    m, e = _split(x)  # x = m 2^e, m in [1, 2)
    big = m > _SQRT2
    m = m * 0.5 if big else m
    ef = e + 1.0 if big else e  # m in [sqrt(2)/2, sqrt(2))
    f = m - 1.0
    s = f / (2.0 + f)  # log m = 2 atanh s, |s| <= 0.1716
    z = s * s
    p = 1.0 / 23.0
    p = p * z + 1.0 / 21.0
    p = p * z + 1.0 / 19.0
    p = p * z + 1.0 / 17.0
    p = p * z + 1.0 / 15.0
    p = p * z + 1.0 / 13.0
    p = p * z + 1.0 / 11.0
    p = p * z + 1.0 / 9.0
    p = p * z + 1.0 / 7.0
    p = p * z + 1.0 / 5.0
    p = p * z + 1.0 / 3.0
    r = ef * _LN2_HI + ((2.0 * s + 2.0 * s * z * p) + ef * _LN2_LO)
    r = math.nan if not x > 0.0 else r
    return x if x == math.inf else r


@njit(**KERNEL, inline="always")
def exp_(x):
    """e**x (0 below -708, inf above 709.78, NaN for NaN)."""
    xc = min(max(x, -708.0), 709.0)
    n = np.floor(xc * _INV_LN2 + 0.5)
    r = (xc - n * _LN2_HI) - n * _LN2_LO  # |r| <= ln2 / 2
    p = 1.0 / 6227020800.0  # 1/13!
    p = p * r + 1.0 / 479001600.0
    p = p * r + 1.0 / 39916800.0
    p = p * r + 1.0 / 3628800.0
    p = p * r + 1.0 / 362880.0
    p = p * r + 1.0 / 40320.0
    p = p * r + 1.0 / 5040.0
    p = p * r + 1.0 / 720.0
    p = p * r + 1.0 / 120.0
    p = p * r + 1.0 / 24.0
    p = p * r + 1.0 / 6.0
    p = p * r + 0.5
    p = p * r * r + r
    y = (1.0 + p) * _pow2(n)
    y = 0.0 if x < -708.0 else y
    y = math.inf if x > 709.78 else y
    return y + (x - x)  # NaN stays NaN


@njit(**KERNEL, inline="always")
def pow_(x, y):
    """x**y for x > 0 (NaN for x <= 0 or NaN)."""
    return exp_(y * log_(x))


@njit(**KERNEL, inline="always")
def sin_cos(x):
    """(sin x, cos x), accurate for |x| up to ~1e5 (reduction by pi/2 in two parts)."""
    n = np.floor(x * _TWO_OVER_PI + 0.5)
    r = (x - n * _PIO2_HI) - n * _PIO2_LO  # |r| <= pi/4
    z = r * r
    s = -1.0 / 1307674368000.0  # -1/15!
    s = s * z + 1.0 / 6227020800.0
    s = s * z - 1.0 / 39916800.0
    s = s * z + 1.0 / 362880.0
    s = s * z - 1.0 / 5040.0
    s = s * z + 1.0 / 120.0
    s = s * z - 1.0 / 6.0
    s = r + r * z * s
    c = 1.0 / 20922789888000.0  # 1/16!
    c = c * z - 1.0 / 87178291200.0
    c = c * z + 1.0 / 479001600.0
    c = c * z - 1.0 / 3628800.0
    c = c * z + 1.0 / 40320.0
    c = c * z - 1.0 / 720.0
    c = c * z + 1.0 / 24.0
    c = 1.0 - 0.5 * z + z * z * c
    q = n - 4.0 * np.floor(n * 0.25)  # quadrant 0..3
    sin_x = c if q == 1.0 else (-s if q == 2.0 else (-c if q == 3.0 else s))
    cos_x = -s if q == 1.0 else (-c if q == 2.0 else (s if q == 3.0 else c))
    return sin_x, cos_x
