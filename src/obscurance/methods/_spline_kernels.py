"""Compiled (numba) kernels of the spline method: the plane fit and the fused evaluation.

They compute exactly what the numpy reference in :mod:`obscurance.methods.spline` computes
(:func:`~obscurance.methods.spline.fit_planes` and
:func:`~obscurance.methods.spline.hermite_surface` followed by ρ̄), in one pass each, without
whole-window temporaries. Each output value is computed by the same operations in the same
order whatever the window, so tiled results stay bit-identical. Serial and free of the GIL on
purpose: the pipeline parallelises over windows with worker threads.
"""

from __future__ import annotations

import math

import numpy as np
from .._jit import njit


@njit(cache=True, nogil=True)
def fit_pieces(dem, valid, top, left, ny, nx, py, px, min_count, min_det):
    """Least-squares plane of every piece of the padded lattice.

    Piece ``(j, i)`` covers array rows ``[j*ny - top, (j+1)*ny - top)`` and columns
    ``[i*nx - left, (i+1)*nx - left)``; pixels outside the array count as nodata.

    Returns value, slope_x, slope_y (float64, shape (py, px)) and usable (bool).
    """
    rows, cols = dem.shape
    value = np.zeros((py, px))
    slope_x = np.zeros((py, px))
    slope_y = np.zeros((py, px))
    usable = np.zeros((py, px), dtype=np.bool_)
    half_x = nx / 2.0
    half_y = ny / 2.0
    for j in range(py):
        r_start = j * ny - top
        for i in range(px):
            c_start = i * nx - left
            s1 = 0.0
            sx = 0.0
            sy = 0.0
            sxx = 0.0
            syy = 0.0
            sxy = 0.0
            sz = 0.0
            sxz = 0.0
            syz = 0.0
            for a in range(ny):
                r = r_start + a
                if r < 0 or r >= rows:
                    continue
                v = a + 0.5 - half_y
                for b in range(nx):
                    c = c_start + b
                    if c < 0 or c >= cols or not valid[r, c]:
                        continue
                    z = np.float64(dem[r, c])
                    if not math.isfinite(z):
                        continue
                    u = b + 0.5 - half_x
                    s1 += 1.0
                    sx += u
                    sy += v
                    sxx += u * u
                    syy += v * v
                    sxy += u * v
                    sz += z
                    sxz += z * u
                    syz += z * v
            ok, level, gx, gy = plane_from_sums(s1, sx, sy, sxx, syy, sxy, sz, sxz, syz,
                                                min_count, min_det)
            if ok:
                value[j, i] = level
                slope_x[j, i] = gx
                slope_y[j, i] = gy
                usable[j, i] = True
    return value, slope_x, slope_y, usable


@njit(cache=True, nogil=True)
def hermite_interval(x, n):
    """The pivot interval holding pixel-centre coordinate ``x`` (pivots at ``i*n + n/2``) and
    the position ``t`` in [0, 1) within it."""
    xx = x + 0.5 - n / 2.0
    index = int(math.floor(xx / n))
    return index, (xx - index * n) / n


@njit(cache=True, nogil=True)
def plane_from_sums(s1, sx, sy, sxx, syy, sxy, sz, sxz, syz, min_count, min_det):
    """The least-squares plane of a piece from its moment sums (u, v from the piece's centre).

    Returns (usable, value at the centre, slope x, slope y); not usable with fewer than
    ``min_count`` pixels or a covariance determinant of their positions below ``min_det``.
    """
    if s1 < min_count:
        return False, 0.0, 0.0, 0.0
    mu_x = sx / s1
    mu_y = sy / s1
    z_mean = sz / s1
    cxx = sxx / s1 - mu_x * mu_x
    cyy = syy / s1 - mu_y * mu_y
    cxy = sxy / s1 - mu_x * mu_y
    det = cxx * cyy - cxy * cxy
    if det < min_det:
        return False, 0.0, 0.0, 0.0
    czx = sxz / s1 - mu_x * z_mean
    czy = syz / s1 - mu_y * z_mean
    gx = (czx * cyy - czy * cxy) / det
    gy = (cxx * czy - cxy * czx) / det
    return True, z_mean - gx * mu_x - gy * mu_y, gx, gy


@njit(cache=True, nogil=True)
def _hermite(x, n):
    """Interval index and the four Hermite weights at pixel-centre coordinate ``x``."""
    index, t = hermite_interval(x, n)
    t2 = t * t
    t3 = t2 * t
    return (index, 2 * t3 - 3 * t2 + 1, -2 * t3 + 3 * t2, (t3 - 2 * t2 + t) * n,
            (t3 - t2) * n)


@njit(cache=True, nogil=True)
def evaluate(dem, valid, value, slope_x, slope_y, known, top, left, ny, nx,
             r0, r1, c0, c1, offset, decay):
    """W = exp(-k max(Ψ - Φ - C, 0)) for array rows r0:r1 and columns c0:c1 (float32, NaN
    where there is no data). ``top``/``left`` place the pivot lattice as in :func:`fit_pieces`.
    """
    px = value.shape[1]
    out = np.empty((r1 - r0, c1 - c0), dtype=np.float32)
    n_cols = c1 - c0
    col_index = np.empty(n_cols, dtype=np.int64)
    t00 = np.empty(n_cols)
    t01 = np.empty(n_cols)
    t10 = np.empty(n_cols)
    t11 = np.empty(n_cols)
    for q in range(n_cols):
        i, a, b, c, d = _hermite(np.float64(c0 + q + left), nx)
        col_index[q] = i
        t00[q] = a
        t01[q] = b
        t10[q] = c
        t11[q] = d
    along_a = np.empty(px)
    along_b = np.empty(px)
    along_k = np.empty(px, dtype=np.bool_)
    for r in range(r0, r1):
        j, s00, s01, s10, s11 = _hermite(np.float64(r + top), ny)
        # Ψ(x_i, y) and ∂Ψ/∂x(x_i, y) along every pivot column (twist = 0).
        for i in range(px):
            k = known[j, i] and known[j + 1, i]
            along_k[i] = k
            if k:
                along_a[i] = (s00 * value[j, i] + s01 * value[j + 1, i]
                              + s10 * slope_y[j, i] + s11 * slope_y[j + 1, i])
                along_b[i] = s00 * slope_x[j, i] + s01 * slope_x[j + 1, i]
        for q in range(n_cols):
            c = c0 + q
            if not valid[r, c]:
                out[r - r0, q] = np.nan
                continue
            phi = np.float64(dem[r, c])
            if not math.isfinite(phi):
                out[r - r0, q] = np.nan
                continue
            i = col_index[q]
            if along_k[i] and along_k[i + 1]:
                psi = (t00[q] * along_a[i] + t01[q] * along_a[i + 1]
                       + t10[q] * along_b[i] + t11[q] * along_b[i + 1])
                depth = psi - phi
            else:
                depth = 0.0
            excess = depth - offset
            out[r - r0, q] = math.exp(-decay * excess) if excess > 0.0 else 1.0
    return out
