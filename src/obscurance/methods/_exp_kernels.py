"""Compiled (numba) kernel: float32 W = exp(−A) of a row, vectorised, bit-identical to libm.

``math.exp`` in a numba loop is a call to the C library per pixel, which no compiler
vectorises; on the default method's rows it was about a tenth of the work.
:func:`exp_negative_row` computes exp(−A) for a whole row in vector instructions and rounds
it to float32, and takes the C library's ``exp`` for the few pixels where the two could
round differently, so the float32 result is the one ``np.float32(math.exp(-a))`` gives,
bit for bit:

* **range reduction** (Cody–Waite): −A = n ln 2 + r with n = round(−A / ln 2) and
  |r| <= ln 2 / 2 (ln 2 in two parts, the first with 21 trailing zero bits, so that n times
  it is exact); n is found by adding 1.5 × 2^52, whose last bits then hold it;
* **exp(r)** by its Taylor series to r^13 (Horner): the series' remainder is below
  (ln 2 / 2)^14 / 14! ≈ 4e-18, well under an ulp, and the rounding of 14 steps adds a few
  ulps at most (measured: at most 1 ulp on 10^8 random A against the C library's exp);
* **scaling** by 2^n: n added to the exponent bits (exact for the range taken here);
* **rounding to float32** drops 29 mantissa bits: the two results round alike unless a
  float32 rounding boundary (the midpoint between two float32 values) lies between them. A
  pixel whose value lies within :data:`MARGIN` ulps (float64) of a midpoint, or whose A lies
  outside [0, :data:`A_MAX`] (float32's normal range, NaN) is recomputed by ``math.exp``:
  about 2 in 10^7 pixels.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit

#: −A / ln 2 + SHIFT rounds −A / ln 2 to an integer held in the mantissa's last bits.
SHIFT = 1.5 * 2.0 ** 52
INV_LN2 = 1.0 / math.log(2.0)
#: ln 2 split (fdlibm's): the first part has 21 trailing zero bits, so n × LN2_HI is exact.
LN2_HI = 6.93147180369123816490e-01
LN2_LO = 1.90821492927058770002e-10
#: The largest A taken here: exp(−A_MAX) stays a normal float32 (float32's smallest normal
#: is 2^−126 ≈ e^−87.3).
A_MAX = 80.0
#: Float64 ulps between this kernel's and the C library's exp, at most (they are within a
#: few; a pixel this near a float32 rounding boundary is recomputed by the C library).
MARGIN = 64
#: The mantissa bits float32 drops, and the midpoint between two float32 values in them.
DROPPED = (1 << 29) - 1
MIDPOINT = 1 << 28
#: The bits of SHIFT (a float64).
SHIFT_BITS = 0x4338000000000000


@njit(cache=True, nogil=True, error_model="numpy")
def exp_negative_row(a, ok, out, scaled, bits, risky):
    """``out[q] = np.float32(math.exp(-a[q]))`` where ``ok[q]``, NaN elsewhere, bit for bit.

    Parameters
    ----------
    a : ndarray of float64, shape (n,)
        The exponents A (W = exp(−A)).
    ok : ndarray of bool, shape (n,)
    out : ndarray of float32, shape (n,)
        Written.
    scaled : ndarray of float64, shape (n,)
        Scratch: holds exp(r), then the result.
    bits : ndarray of float64, shape (n,)
        Scratch: holds −A / ln 2 + SHIFT.
    risky : ndarray of bool, shape (n,)
        Scratch: where ``math.exp`` decides.
    """
    n = a.shape[0]
    c2 = 1.0 / 2.0
    c3 = 1.0 / 6.0
    c4 = 1.0 / 24.0
    c5 = 1.0 / 120.0
    c6 = 1.0 / 720.0
    c7 = 1.0 / 5040.0
    c8 = 1.0 / 40320.0
    c9 = 1.0 / 362880.0
    c10 = 1.0 / 3628800.0
    c11 = 1.0 / 39916800.0
    c12 = 1.0 / 479001600.0
    c13 = 1.0 / 6227020800.0
    for q in range(np.uint64(0), np.uint64(n)):
        x = -a[q]
        shifted = x * INV_LN2 + SHIFT
        k = shifted - SHIFT
        r = (x - k * LN2_HI) - k * LN2_LO
        p = c12 + r * c13
        p = c11 + r * p
        p = c10 + r * p
        p = c9 + r * p
        p = c8 + r * p
        p = c7 + r * p
        p = c6 + r * p
        p = c5 + r * p
        p = c4 + r * p
        p = c3 + r * p
        p = c2 + r * p
        p = 1.0 + r * p
        p = 1.0 + r * p
        bits[q] = shifted
        scaled[q] = p
    exponent_bits = bits.view(np.int64)
    value_bits = scaled.view(np.int64)
    count = 0
    for q in range(np.uint64(0), np.uint64(n)):
        y = value_bits[q] + ((exponent_bits[q] - SHIFT_BITS) << 52)
        value_bits[q] = y
        near = abs((y & DROPPED) - MIDPOINT) <= MARGIN
        outside = not (a[q] >= 0.0 and a[q] <= A_MAX)
        flag = near or outside
        risky[q] = flag
        count += 1 if flag else 0
    nan = np.float32(np.nan)
    for q in range(np.uint64(0), np.uint64(n)):
        out[q] = np.float32(scaled[q]) if ok[q] else nan
    if count:
        for q in range(n):
            if risky[q] and ok[q]:
                out[q] = math.exp(-a[q])
