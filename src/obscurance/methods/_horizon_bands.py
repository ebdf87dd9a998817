"""Compiled (numba) pieces of the horizon integral: the closed-form weight and deficit of a
band of rays, and the unobstructed weight of an azimuth; see :mod:`.horizon`.

Single precision where noted (relative error ~1e-6 per band), double precision sums.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

from .._jit import numba as nb

SUB = 0.1  # ray bands wider than this (radians) are split into equal-angle pieces
TAN_SUB = math.tan(SUB)
_MAGIC = np.float32(1.5 * 2.0 ** 23)  # x + _MAGIC - _MAGIC rounds a float32 to an integer
_F0 = np.float32(0.0)
_F1 = np.float32(1.0)
_FH = np.float32(0.5)


@intrinsic
def _pow2_f32(typingctx, n):
    """``2**n`` as float32 for an integral float32 ``n`` in [-126, 127]: the exponent field
    written directly (convert, add the bias, shift, reinterpret: vectorisable)."""
    if n != types.float32:
        return None

    def codegen(context, builder, signature, args):
        i32 = ir.IntType(32)
        e = builder.add(builder.fptosi(args[0], i32), ir.Constant(i32, 127))
        return builder.bitcast(builder.shl(e, ir.Constant(i32, 23)), ir.FloatType())

    return types.float32(types.float32), codegen


@nb.njit(cache=True, error_model="numpy", inline="always")
def _exp_neg32(x):
    """``exp(x)`` for float32 ``x <= 0`` from basic arithmetic (vectorisable: no table).

    ``x = n ln 2 + r`` with ``n`` the nearest integer (the float32 magic-number rounding),
    ``exp(r)`` by its series, times ``2**n`` (its exponent field written directly). Relative
    error < 3e-7; arguments below -87 give ``exp(-87)``, and any other argument (positive,
    NaN) ``exp(0)``.
    """
    x = x if x < _F0 else _F0
    x = x if x > np.float32(-87.0) else np.float32(-87.0)
    n = (x * np.float32(1.44269504) + _MAGIC) - _MAGIC  # round to nearest: |r| <= ln2/2
    r = (x - n * np.float32(0.693359375)) - n * np.float32(-2.12194440e-4)
    p = _F1 + r * (_F1 + r * (_FH + r * (np.float32(1.0 / 6.0) + r * (np.float32(1.0 / 24.0) + r * (
        np.float32(1.0 / 120.0) + r * np.float32(1.0 / 720.0))))))
    return p * _pow2_f32(n)  # (n in [-126, 0]: a normal number; one rounding, if any)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _atan(x):
    """``atan(x)`` from basic arithmetic (vectorisable), error < 1e-11."""
    ax = abs(x)
    big = ax > 1.0
    y = 1.0 / ax if big else ax
    mid = y > 0.41421356237309503
    y = (y - 1.0) / (y + 1.0) if mid else y  # |y| <= tan(pi/8)
    y2 = y * y
    p = y * (1.0 - y2 * (1.0 / 3.0 - y2 * (1.0 / 5.0 - y2 * (1.0 / 7.0 - y2 * (1.0 / 9.0 - y2 * (
        1.0 / 11.0 - y2 * (1.0 / 13.0 - y2 * (1.0 / 15.0 - y2 * (1.0 / 17.0 - y2 * (
            1.0 / 19.0 - y2 * (1.0 / 21.0 - y2 * (1.0 / 23.0))))))))))))
    p = p + 0.7853981633974483 if mid else p
    p = 1.5707963267948966 - p if big else p
    return p if x >= 0.0 else -p


@nb.njit(cache=True, error_model="numpy", inline="always")
def band_deficit(t0, dt, s, tp, d, dp, dec):
    """Deficit of one narrow band of rays (float32 arguments and result; vectorisable).

    The band holds the rays with elevation tangent in ``(t0, t0 + dt]`` (at most ``SUB``
    radians wide) in an azimuth whose tangent plane has tangent ``s``; they first hit the
    terrain between the previous sample (distance ``dp``, tangent ``tp``) and the current one
    (``d``, ``t0 + dt``); ``dec`` is the decay per metre.

    * weight ``int_{t0}^{t1} (t - s) / (1 + t^2)^2 dt = G(t1) - G(t0)``,
      ``G(t) = -1 / (2 (1 + t^2)) - s (t / (1 + t^2) + atan t) / 2``, in
      closed form written without cancellation (the arctangent difference
      ``atan(u)``, ``u = dt / (1 + t0 t1)``, by its series);
    * times ``exp(-decay * L)`` for the ray at the band's middle angle,
      tangent ``tm``: ``L = x sqrt(1 + tm^2)`` with ``x`` the horizontal
      distance where that ray crosses the straight terrain segment between
      the two samples (``x = d`` if the previous sample is not terrain).

    Single precision: the deficit to ~1e-6 relative.
    """
    t1 = t0 + dt
    den = _F1 + t0 * t1
    p0 = _F1 + t0 * t0
    p1 = _F1 + t1 * t1
    inv = _F1 / (den * p0 * p1)
    q01 = den * inv  # 1 / ((1 + t0^2)(1 + t1^2))
    u = dt * p0 * p1 * inv  # tan(a1 - a0) <= tan(SUB)
    u2 = u * u
    at = u * (_F1 - u2 * (np.float32(1.0 / 3.0) - u2 * (np.float32(0.2) - u2 * np.float32(1.0 / 7.0))))
    dg = _FH * dt * q01 * (t0 + t1) - _FH * s * (dt * (_F1 - t0 * t1) * q01 + at)
    dg = dg if dg > _F0 else _F0
    # middle angle: tm = tan(a0 + h) = A / B with tan(h) = tau (half-angle series), B > 0
    tau = _FH * u * (_F1 - u2 * (np.float32(0.25) - u2 * np.float32(0.125)))
    aa = t0 + tau
    bb = _F1 - t0 * tau
    # crossing with the terrain segment: x = dp + (d - dp) * f0 / (f0 + f1)
    f0 = (aa - tp * bb) * dp  # (tm - tp) * dp * B
    f0 = f0 if f0 > _F0 else _F0
    f1 = (t1 * bb - aa) * d  # (t1 - tm) * d * B
    f1 = f1 if f1 > np.float32(1e-30) else np.float32(1e-30)
    x = dp + (d - dp) * (f0 / (f0 + f1))
    x = x if tp > np.float32(-np.inf) else d  # (NaN or -inf: not terrain)
    sec = math.sqrt(aa * aa + bb * bb) / bb  # sqrt(1 + tm^2)
    return dg * _exp_neg32(-dec * x * sec)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def band_deficits(n, r0, rdt, rs, rp, rd, rdp, decay, out):
    """:func:`band_deficit` of ``n`` buffered bands (a vectorised float32 loop): band ``i``
    has ``t0 = r0[i]``, ``dt = rdt[i]``, ``s = rs[i]``, ``tp = rp[i]``, ``d = rd[i]``,
    ``dp = rdp[i]``."""
    dec = np.float32(decay)
    for i in range(n):
        out[i] = band_deficit(r0[i], rdt[i], rs[i], rp[i], rd[i], rdp[i], dec)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def flush(n, pix, r0, rdt, rs, rp, rd, rdp, decay, dbuf, dacc):
    """Evaluate ``n`` buffered bands and add band ``i`` to ``dacc[pix[i]]``.

    A pixel's bands (for one azimuth) are buffered together and in order, and its ``dacc``
    starts at 0, so each pixel's sum is formed in the same order whenever the buffer is
    flushed.
    """
    band_deficits(n, r0, rdt, rs, rp, rd, rdp, decay, dbuf)
    for i in range(n):
        c = pix[i]
        dacc[c] = dacc[c] + dbuf[i]


@nb.njit(cache=True, nogil=True, error_model="numpy")
def split_band(n, t0, t1, s, tp, d, dp, r0, rdt, rs, rp, rd, rdp):
    """Buffer the band ``(t0, t1]`` as pieces of equal angle, at most ``SUB`` rad.

    The band's rays cross the terrain segment from the previous sample (distance ``dp``,
    tangent ``tp``) to the current one (``d``, tangent ``t1``). :func:`band_deficit` takes
    the top of its band for the current sample's tangent, so a piece ``(tl, tr]`` is given
    the part of that segment below the ray of tangent ``tr``: from the previous sample to
    the point where that ray crosses the segment (horizontal distance ``xr``; ``d`` for the
    last piece, and when the previous sample is not terrain).
    """
    dal = math.atan2(t1 - t0, 1.0 + t0 * t1)  # angle of the band, in (0, pi)
    nsub = int(math.ceil(dal / SUB))
    tau = math.tan(dal / nsub)
    terrain_before = tp > -np.inf  # (NaN or -inf: not terrain)
    tl = t0
    for j in range(nsub):
        # tan(a + step) by the addition formula; the last piece ends at t1 exactly
        tr = t1 if j == nsub - 1 else (tl + tau) / (1.0 - tl * tau)
        xr = d
        if terrain_before and j < nsub - 1:
            g0 = (tr - tp) * dp  # the previous sample below the ray tr, the current one above
            g1 = (t1 - tr) * d
            if g0 + g1 > 0.0:
                xr = dp + (d - dp) * (g0 / (g0 + g1))
        r0[n] = tl
        rdt[n] = tr - tl
        rs[n] = s
        rp[n] = tp
        rd[n] = xr
        rdp[n] = dp
        n += 1
        tl = tr
    return n


@nb.njit(cache=True, nogil=True, error_model="numpy")
def tangent_weights(n, sv, paired, first_half, tsum):
    """Add the unobstructed weight ``T(s)`` of one azimuth (vectorised).

    ``T(s) = int_s^inf (t - s) / (1 + t^2)^2 dt = 1/2 - s pi/4 + s atan(s)/2``;
    with ``paired`` directions the opposite azimuth (tangent ``-s``) is added
    at the same time, ``T(s) + T(-s) = 1 + s atan(s)``.
    """
    if paired:
        if first_half:
            for c in range(n):
                s = sv[c]
                tsum[c] += 1.0 + s * _atan(s)
    else:
        for c in range(n):
            s = sv[c]
            tsum[c] += 0.5 - s * (0.25 * math.pi) + 0.5 * s * _atan(s)

