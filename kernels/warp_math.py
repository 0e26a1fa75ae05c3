"""float32 ``log2`` and ``pow`` for the Warp device model as straight-line arithmetic, no libm call.

libm's ``log2f``/``powf`` are calls, so a CPU loop over slots that makes them stays scalar; these are
bit reductions, a division and Horner steps, so Clang's loop vectoriser runs a loop of them 8 slots at a
time (warp-lang >= 1.20 compiles CPU kernels for the host's vector units, ``-march=native``).

- :func:`log2`: ``x = 2^e m``, ``m`` in [sqrt(1/2), sqrt(2)) from the bits (exact), ``log2 m = (2 / ln 2)
  atanh(s)`` with ``s = (m - 1) / (m + 1)``, ``|s| <= 0.1716``, by its odd series to ``s^9`` (truncation
  under 2e-9 of the value).
- :func:`pow`: ``x^y = 2^(y e + y log2 m)``. The product ``y e`` carries most of the exponent and would
  lose the low bits of a float32 ``y log2 x`` (at ``|y log2 x| ~ 20`` an ulp of the exponent is 2e-6 of
  the result), so ``y`` is split into 12 high bits, whose product with the integer ``e`` (``|e| <= 128``,
  8 bits) is exact, and the rest: the integer part of the exact product leaves the polynomial with a
  reduced argument ``|f| <~ 1/2`` summed from small terms. ``2^f`` is its Taylor series to degree 7
  (truncation under 5e-9), times ``2^k`` from the bits.

Over the model's arguments (a squared distance floored at ``DIST_FLOOR^2``, ``1 + SNR``) ``pow`` is within
2.7 ulp and ``log2`` within 3.8 ulp (near ``x = 1``) of the correctly rounded value (``tests/test_kernel_math.py``).
Domain: ``x`` positive, finite, normal; any other ``x`` gives NaN. docs/kernels.md, "Warp's GA engine on the CPU".
"""

from __future__ import annotations

import warp as wp

INV_LN2_2 = 2.0 / 0.6931471805599453
LN2 = 0.6931471805599453
SQRT_HALF_BITS = wp.constant(0x3F3504F3)
"""float32 bit pattern of sqrt(1/2): the reduction puts the mantissa in [sqrt(1/2), sqrt(2))."""
HIGH_MASK = wp.constant(-4096)
"""Keeps the sign, exponent and 11 leading mantissa bits of a float32 (12 significant bits)."""
NAN_BITS = wp.constant(0x7FC00000)
MIN_NORMAL = 1.1754944e-38
MAX_FLOAT = 3.4028235e38


@wp.func
def reduced(x: float) -> wp.vec2:
    """``(e, log2 m)`` of ``x = 2^e m``, ``m`` in [sqrt(1/2), sqrt(2)): ``e`` exact, ``|log2 m| <= 1/2``."""
    b = wp.cast(x, wp.int32)
    e = (b - SQRT_HALF_BITS) >> 23
    m = wp.cast(b - (e << 23), wp.float32)
    s = (m - 1.0) / (m + 1.0)
    s2 = s * s
    p = 1.0 / 9.0
    p = p * s2 + 1.0 / 7.0
    p = p * s2 + 1.0 / 5.0
    p = p * s2 + 1.0 / 3.0
    p = p * s2 + 1.0
    return wp.vec2(float(e), s * p * INV_LN2_2)


@wp.func
def in_domain(x: float, value: float) -> float:
    """``value`` where ``x`` is positive, finite and normal, else NaN."""
    nan = wp.cast(NAN_BITS, wp.float32)
    return wp.where(x >= MIN_NORMAL, wp.where(x <= MAX_FLOAT, value, nan), nan)


@wp.func
def log2(x: float) -> float:
    """float32 ``log2(x)``."""
    r = reduced(x)
    return in_domain(x, r[0] + r[1])


@wp.func
def exp2_split(k: float, f: float) -> float:
    """``2^(k + f)`` for an integer ``k`` in [-250, 250] and ``|f| <= 0.6``: ``2^f`` by its Taylor series to
    degree 7 times ``2^k`` as two exact powers of two (each within float32's normal range)."""
    r = f * LN2
    p = 1.0 / 5040.0
    p = p * r + 1.0 / 720.0
    p = p * r + 1.0 / 120.0
    p = p * r + 1.0 / 24.0
    p = p * r + 1.0 / 6.0
    p = p * r + 0.5
    p = p * r + 1.0
    p = p * r + 1.0
    k1 = int(k) >> 1
    k2 = int(k) - k1
    return p * wp.cast((k1 + 127) << 23, wp.float32) * wp.cast((k2 + 127) << 23, wp.float32)


@wp.func
def pow(x: float, y: float) -> float:
    """float32 ``x^y`` as ``2^(y e + y log2 m)`` with the exact product of ``e`` and the 12 high bits of ``y``
    (module docstring); results beyond float32's range round to 0 or inf."""
    r = reduced(x)
    y_hi = wp.cast(wp.cast(y, wp.int32) & HIGH_MASK, wp.float32)
    big = y_hi * r[0]  # exact: 12 x 8 significant bits
    k = wp.clamp(wp.floor(big + 0.5), -250.0, 250.0)
    f = (big - k) + ((y - y_hi) * r[0] + y * r[1])
    kf = wp.floor(f + 0.5)
    return in_domain(x, exp2_split(wp.clamp(k + kf, -250.0, 250.0), f - kf))
