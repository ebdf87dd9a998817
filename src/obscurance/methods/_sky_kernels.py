"""Compiled (numba) kernels of the sky light: the horizon tangents per pixel and azimuth,
the sky's per-azimuth tables applied to them, and the visible fraction of a sun disc; see
:mod:`.sky` for what they compute.

The horizon tangents are the horizon method's samples, taken by its sampler
(:func:`._horizon_sampler.row_tables`, :func:`._horizon_sampler.sample_tangents` on the far
field of :func:`._horizon_sampler.build_far_field`), kept as a running maximum instead of
being turned into bands of W: no sampling code of its own.
Serial and free of the GIL: :class:`.sky.HorizonSampler` runs rows on threads.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import numba as nb

from ._horizon_sampler import gradient, raise_maxima, row_tables, sample_tangents


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _row_heights(z, r, c0, ncol, zp, zp32):
    """The pixels' own heights of row ``r`` (``inf`` where P is nodata: no sample rises above
    it), float64 and float32, as :func:`._horizon_sampler.sample_tangents` takes them."""
    for i in range(ncol):
        v = z[r, c0 + i]
        zp[i] = v if v > -np.inf else np.inf
        zp32[i] = np.float32(zp[i])


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ray_maxima(z, zscale, far, tables, r, a, sa, ca, c0, ncol, dxr, dy, zp, zp32, tcur, bmax):
    """The horizon tangent of each pixel of row ``r`` in direction ``a`` into ``bmax``: the
    running maximum of :func:`._horizon_sampler.sample_tangents` over the ray's samples
    (-inf: no sample is terrain; a sample from nodata, NaN, never raises it). The samples'
    distances are not needed (an empty ``dcur``)."""
    no_distances = tcur[:0]
    ninf = np.float32(-np.inf)
    for i in range(ncol):
        bmax[i] = ninf
    lo = 0
    hi = ncol
    for k in range(tables[0][a]):
        lo, hi = sample_tangents(z, zscale, far, tables, r, a, k, sa, ca, c0, lo, hi, dxr, dy,
                                 zp, zp32, tcur, no_distances)
        if hi <= lo:
            break  # the ray has left the array; later samples are further out
        raise_maxima(bmax[lo:hi], tcur[lo:hi])


@nb.njit(cache=True, nogil=True, error_model="numpy")
def tangent_rows(z, zscale, dx_m, dy, radius, sin_a, cos_a, near, coarse, far, r0, r_first,
                 r1, c0, c1, out):
    """Horizon elevation tangents of the rows ``[r_first, r1)`` and columns ``[c0, c1)`` of
    ``z`` (``zscale`` metres per unit, nodata = -inf) into ``out[a, r - r0, c - c0]``.

    The tangent is the largest ``(h_k - h_P) / d_k`` (single precision) over the samples
    ``k`` of the ray of azimuth ``a``: the horizon method's samples (exact near P, the far
    field's windows centred on the ray beyond ``near`` steps; ``far`` from
    :func:`._horizon_sampler.build_far_field`), computed by its
    :func:`._horizon_sampler.sample_tangents`; ``-inf`` where no sample is terrain (the ray
    leaves the data at once, or P is nodata). A sample interpolated from a nodata pixel never
    raises the horizon.
    """
    nd = sin_a.shape[0]
    ncol = c1 - c0
    if ncol <= 0:
        return
    tcur = np.empty(ncol, np.float32)
    zp = np.empty(ncol)
    zp32 = np.empty(ncol, np.float32)
    for r in range(r_first, r1):
        dxr = dx_m[r]
        tables = row_tables(dxr, dy, radius, sin_a, cos_a, near, coarse)
        _row_heights(z, r, c0, ncol, zp, zp32)
        for a in range(nd):
            _ray_maxima(z, zscale, far, tables, r, a, sin_a[a], cos_a[a], c0, ncol, dxr, dy,
                        zp, zp32, tcur, out[a, r - r0])


@nb.njit(cache=True, nogil=True, error_model="numpy")
def sky_light_rows(z, zscale, dx_m, dy, radius, sin_a, cos_a, near, coarse, far, tables, norm,
                   r0, r_first, r1, c0, c1, out):
    """S of the rows ``[r_first, r1)`` and columns ``[c0, c1)`` of ``z`` for each sky ``k``
    of ``tables`` into ``out[k, r - r0, c - c0]`` (float32, NaN at nodata): per row and
    azimuth, the horizon tangents of :func:`tangent_rows` (the same samples, the same
    values) and at once the azimuth's shares (:func:`sky_shares`), so that no tangent is
    stored.

    ``tables[k, a, j, m]`` for ``m = 0, 1, 2``: the sky's integrals over azimuth ``a``'s
    sector of ``L sin e cos e``, ``L cos^2 e sin(phi)`` and ``L cos^2 e cos(phi)`` from the
    elevation of grid node ``j`` (``u = tan e / (1 + tan e)`` evenly spaced on [0, 1]) to the
    zenith; ``norm[k]`` the flat open plain's. S is the sum of the shares over ``norm[k]``
    and the normal's length.
    """
    nk = tables.shape[0]
    nd = sin_a.shape[0]
    ncol = c1 - c0
    if ncol <= 0:
        return
    tcur = np.empty(ncol, np.float32)
    bmax = np.empty(ncol, np.float32)
    zp = np.empty(ncol)
    zp32 = np.empty(ncol, np.float32)
    gx = np.empty(ncol)
    gy = np.empty(ncol)
    inv_n = np.empty(ncol)
    acc = np.empty((nk, ncol))
    node = np.empty(ncol, np.int32)
    frac = np.empty(ncol)
    for r in range(r_first, r1):
        dxr = dx_m[r]
        rt = row_tables(dxr, dy, radius, sin_a, cos_a, near, coarse)
        _row_heights(z, r, c0, ncol, zp, zp32)
        _row_normals(z, zscale, r, c0, ncol, dxr, dy, gx, gy, inv_n)
        acc[:] = 0.0
        for a in range(nd):
            sa = sin_a[a]
            ca = cos_a[a]
            _ray_maxima(z, zscale, far, rt, r, a, sa, ca, c0, ncol, dxr, dy, zp, zp32, tcur,
                        bmax)
            for k in range(nk):
                sky_shares(bmax, gx, gy, sa, ca, tables[k, a], acc[k], node, frac)
        for k in range(nk):
            for i in range(ncol):
                out[k, r - r0, i] = np.float32(acc[k, i] * inv_n[i] / norm[k])


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _row_normals(z, zscale, r, c0, ncol, dxr, dy, gx, gy, inv_n):
    """The gradient (metres per metre) of row ``r``'s pixels and one over the normal's
    length ``|(-g_x, -g_y, 1)|`` (NaN at nodata)."""
    for i in range(ncol):
        c = c0 + i
        if z[r, c] > -np.inf:
            g1, g2 = gradient(z, r, c, dxr, dy)
            gx[i] = g1 * zscale
            gy[i] = g2 * zscale
            inv_n[i] = 1.0 / math.sqrt(1.0 + gx[i] * gx[i] + gy[i] * gy[i])
        else:
            gx[i] = 0.0
            gy[i] = 0.0
            inv_n[i] = np.nan


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def sky_shares(th, gx, gy, sa, ca, tab, acc, node, frac):
    """Add azimuth ``(sa, ca)``'s share to ``acc`` for pixels of horizon tangents ``th`` and
    gradients ``gx, gy`` (``tab``: its sky's tables, see :func:`sky_light_rows`). The lower
    limit is the highest of the horizon, the tangent plane and the horizontal; a sector's
    negative share (its tangent plane's cut-off taken at its middle azimuth) counts as 0.
    ``node``, ``frac``: scratch of ``th``'s length (the lower limit's table node and the
    fraction beyond it, computed in a vectorised loop before the table look-ups)."""
    top = tab.shape[0] - 1
    ftop = np.float64(top)
    for i in range(th.shape[0]):
        t = np.float64(th[i])
        s = gx[i] * sa + gy[i] * ca
        t = s if s > t else t
        t = t if t > 0.0 else 0.0
        x = (t / (1.0 + t)) * ftop
        j = min(np.int32(x), np.int32(top - 1))  # (int32: a vectorised conversion)
        node[i] = j
        frac[i] = x - j
    for i in range(th.shape[0]):
        j = node[i]
        f = frac[i]
        t1 = tab[j, 0] + f * (tab[j + 1, 0] - tab[j, 0])
        ts = tab[j, 1] + f * (tab[j + 1, 1] - tab[j, 1])
        tc = tab[j, 2] + f * (tab[j + 1, 2] - tab[j, 2])
        v = t1 - gx[i] * ts - gy[i] * tc
        acc[i] += v if v > 0.0 else 0.0


@nb.njit(cache=True, nogil=True, error_model="numpy")
def disc_fraction(tangent, sin_alt, cos_alt, radius_rad, out):
    """The visible fraction of a sun disc of angular radius ``radius_rad`` centred at the
    altitude ``atan2(sin_alt, cos_alt)`` above a horizon of elevation tangent
    ``tangent[i, j]`` (taken level across the disc): the disc's area above a chord at
    ``x = (alt - atan(tangent)) / radius`` radii below its centre,
    ``1 - (acos(x) - x sqrt(1 - x^2)) / pi``; 1 where the tangent is -inf or NaN."""
    alt = math.atan2(sin_alt, cos_alt)
    rows, cols = tangent.shape
    for r in range(rows):
        for c in range(cols):
            t = tangent[r, c]
            if not t > -np.inf:
                out[r, c] = 1.0
                continue
            x = (alt - math.atan(t)) / radius_rad
            if x >= 1.0:
                out[r, c] = 1.0
            elif x <= -1.0:
                out[r, c] = 0.0
            else:
                out[r, c] = 1.0 - (math.acos(x) - x * math.sqrt(1.0 - x * x)) / math.pi
