"""Compiled (numba) kernels of the multiscale method: its levels' surfaces along a row.

* :func:`row_patches` — a Hermite level: the bicubic Hermite patches through the pivots'
  values and slopes, interpolated along y at each pivot column;
* :func:`row_bspline` — a smooth level: the cubic B-spline of the pivots' values, combined
  along y at each pivot column;
* :func:`bspline_cubic` — the B-spline along x on one pivot interval, as a cubic in t.

:func:`~obscurance.methods._multiscale_kernels.evaluate` evaluates them per pixel.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit

from ._spline_kernels import hermite_interval


@njit(cache=True, nogil=True)
def hermite_weights(x, n):
    """Interval, the four Hermite weights and their derivatives (per pixel) at ``x``."""
    index, t = hermite_interval(x, n)
    t2 = t * t
    t3 = t2 * t
    h00 = 2 * t3 - 3 * t2 + 1
    h01 = -2 * t3 + 3 * t2
    h10 = (t3 - 2 * t2 + t) * n
    h11 = (t3 - t2) * n
    d00 = (6 * t2 - 6 * t) / n
    d01 = (-6 * t2 + 6 * t) / n
    d10 = 3 * t2 - 4 * t + 1
    d11 = 3 * t2 - 2 * t
    return index, h00, h01, h10, h11, d00, d01, d10, d11


@njit(cache=True, nogil=True)
def row_patches(r, top, ny, base, n, first, last, value, slope_y, slope_x, known, coverage,
                 a_v, a_x, a_yv, a_yx, a_c, a_k):
    """Row ``r`` of one level: the Hermite patches' columns interpolated along y at each
    pivot column ``first..last`` — Ψ's values (``a_v``) and x-slopes (``a_x``), their
    y-derivatives (``a_yv``, ``a_yx``), the coverage (``a_c``) and whether both pivots are
    known (``a_k``, 1 or 0)."""
    j, s00, s01, s10, s11, e00, e01, e10, e11 = hermite_weights(np.float64(r + top), ny)
    for i in range(first, last + 1):
        k0 = base + j * n + i
        k1 = k0 + n
        if known[k0] and known[k1]:
            a_k[i] = 1.0
            a_v[i] = (s00 * value[k0] + s01 * value[k1]
                      + s10 * slope_y[k0] + s11 * slope_y[k1])
            a_x[i] = s00 * slope_x[k0] + s01 * slope_x[k1]
            a_yv[i] = (e00 * value[k0] + e01 * value[k1]
                       + e10 * slope_y[k0] + e11 * slope_y[k1])
            a_yx[i] = e00 * slope_x[k0] + e01 * slope_x[k1]
            a_c[i] = s00 * coverage[k0] + s01 * coverage[k1]
        else:
            a_k[i] = 0.0


@njit(cache=True, nogil=True)
def row_bspline(r, top, ny, base, n, rows, first, last, value, coverage, known, a_v, a_yv,
                 a_c, a_k):
    """Row ``r`` of a smooth level (the cubic B-spline of the pivots' values): its four pivot
    rows combined at each pivot column ``first - 1 .. last + 1`` — Ψ's values (``a_v``),
    their y-derivatives (``a_yv``), the coverage (``a_c``) and whether all four pivots are
    known (``a_k``, 1 or 0). ``rows`` is the pivot grid's height, ``n`` its width."""
    j, t = hermite_interval(np.float64(r + top), ny)
    u = 1.0 - t
    t2 = t * t
    t3 = t2 * t
    w0 = u * u * u / 6.0
    w1 = (4.0 - 6.0 * t2 + 3.0 * t3) / 6.0
    w2 = (1.0 + 3.0 * t + 3.0 * t2 - 3.0 * t3) / 6.0
    w3 = t3 / 6.0
    d0 = -0.5 * u * u / ny
    d1 = (1.5 * t2 - 2.0 * t) / ny
    d2 = (-1.5 * t2 + t + 0.5) / ny
    d3 = 0.5 * t2 / ny
    inside = j >= 1 and j + 2 < rows
    for i in range(max(first - 1, 0), min(last + 2, n)):
        k0 = base + (j - 1) * n + i
        if not (inside and known[k0] and known[k0 + n] and known[k0 + 2 * n]
                and known[k0 + 3 * n]):
            a_k[i] = 0.0
            continue
        k1 = k0 + n
        k2 = k1 + n
        k3 = k2 + n
        a_k[i] = 1.0
        a_v[i] = w0 * value[k0] + w1 * value[k1] + w2 * value[k2] + w3 * value[k3]
        a_yv[i] = d0 * value[k0] + d1 * value[k1] + d2 * value[k2] + d3 * value[k3]
        a_c[i] = w0 * coverage[k0] + w1 * coverage[k1] + w2 * coverage[k2] + w3 * coverage[k3]


@njit(cache=True, nogil=True)
def bspline_cubic(a, i):
    """The cubic B-spline through ``a[i - 1 .. i + 2]`` on the interval i as p0 + p1 t +
    p2 t² + p3 t³."""
    a0, a1, a2, a3 = a[i - 1], a[i], a[i + 1], a[i + 2]
    return ((a0 + 4.0 * a1 + a2) / 6.0, 0.5 * (a2 - a0), 0.5 * (a0 + a2) - a1,
            (a3 - a0) / 6.0 + 0.5 * (a1 - a2))
