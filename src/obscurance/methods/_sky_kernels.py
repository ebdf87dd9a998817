"""Compiled (numba) kernels of the sky light: the horizon tangents per pixel and azimuth,
the sky's per-azimuth tables applied to them, and the visible fraction of a sun disc; see
:mod:`.sky` for what they compute.

The horizon tangents are sampled with the horizon method's sample schedule and its pyramid
of maxima (:func:`._horizon_kernels.row_tables`, :func:`._horizon_kernels.build_pyramid`):
the same samples, kept as a running maximum instead of being turned into bands of W.
Serial and free of the GIL: :func:`.sky.horizon_tangents` runs rows on threads.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import numba as nb

from ._horizon_kernels import row_tables


@nb.njit(cache=True, nogil=True, error_model="numpy")
def tangent_rows(z, zscale, dx_m, dy, radius, sin_a, cos_a, near, coarse, pyramid, origin_r,
                 origin_c, r0, r_first, r1, c0, c1, out):
    """Horizon elevation tangents of the rows ``[r_first, r1)`` and columns ``[c0, c1)`` of
    ``z`` (``zscale`` metres per unit, nodata = -inf) into ``out[a, r - r0, c - c0]``.

    The tangent is the largest ``(h_k - h_P) / d_k`` (single precision) over the samples
    ``k`` of the ray of azimuth ``a`` (the horizon method's samples: exact near P, the pyramid's cells beyond
    ``near`` steps); ``-inf`` where no sample is terrain (the ray leaves the data at once, or
    P is nodata). A sample interpolated from a nodata pixel never raises the horizon.
    """
    rows, cols = z.shape
    nd = sin_a.shape[0]
    pyr, arg, poff, pr0, pc0, pnr, pnc = pyramid
    ncol = c1 - c0
    if ncol <= 0:
        return
    ninf = np.float32(-np.inf)
    bmax = np.empty(ncol, np.float32)
    zp = np.empty(ncol)
    zp32 = np.empty(ncol, np.float32)
    colf = np.arange(ncol).astype(np.float32)
    cell_h = np.empty(ncol, np.float32)  # a far sample's cell per pixel (see .horizon)
    cell_ee = np.empty(ncol, np.float32)
    cell_mc = np.empty(ncol, np.float32)
    cell_ee2 = np.empty(ncol, np.float32)
    cell_mc2 = np.empty(ncol, np.float32)
    zs32 = np.float32(zscale)
    for r in range(r_first, r1):
        dxr = dx_m[r]
        nk, lv, i0, j0, i1, j1, wt, fro, fco, dist = row_tables(dxr, dy, radius, sin_a, cos_a,
                                                                near, coarse)
        dx32 = np.float32(dxr)
        for i in range(ncol):
            v = z[r, c0 + i]
            zp[i] = v if v > -np.inf else np.inf  # no sample rises above an invalid P
            zp32[i] = np.float32(zp[i])
        for a in range(nd):
            sa = sin_a[a]
            ca = cos_a[a]
            face_c = 0 if sa > 0 else 1
            face_r = 3 if ca > 0 else 2
            for i in range(ncol):
                bmax[i] = ninf
            lo = 0
            hi = ncol
            for k in range(nk[a]):
                iv = zscale / dist[a, k]
                lev = lv[a, k]
                if lev == 0:
                    ia = r + i0[a, k]
                    ib = r + i1[a, k]
                    if min(ia, ib) < 0 or max(ia, ib) >= rows:
                        break
                    ja = j0[a, k]
                    jb = j1[a, k]
                    lo = max(lo, -min(ja, jb) - c0)
                    hi = min(hi, cols - max(ja, jb) - c0)
                    if hi <= lo:
                        break
                    w = wt[a, k]
                    za_row = z[ia, c0 + lo + ja:c0 + hi + ja]
                    zb_row = z[ib, c0 + lo + jb:c0 + hi + jb]
                    zp_s = zp[lo:hi]
                    bm_s = bmax[lo:hi]
                    # the running maximum in the same pass (NaN: a sample from nodata, never
                    # raises it); the tangent rounded to single precision as the horizon's
                    for i in range(np.uint64(hi - lo)):
                        za = za_row[i]
                        t = np.float32(((za + w * (zb_row[i] - za)) - zp_s[i]) * iv)
                        bm_s[i] = t if t > bm_s[i] else bm_s[i]
                else:
                    # the highest pixel of the level-lev cell the ray passes through here, at
                    # its own distance from P (as the horizon method's far samples)
                    gr = origin_r + r
                    iy = (int(math.floor(gr + fro[a, k] + 0.5)) >> lev) - pr0[lev]
                    if iy < 0 or iy >= pnr[lev]:
                        break
                    ax = origin_c + c0 + fco[a, k] + 0.5
                    ncl = pnc[lev]
                    n0 = int(math.floor(ax))
                    while lo < hi and ((n0 + lo) >> lev) - pc0[lev] < 0:
                        lo += 1
                    while hi > lo and ((n0 + hi - 1) >> lev) - pc0[lev] >= ncl:
                        hi -= 1
                    if hi <= lo:
                        break
                    base = poff[lev] + iy * ncl - pc0[lev]
                    i = lo
                    while i < hi:
                        cell = (n0 + i) >> lev
                        q = base + cell
                        h32 = pyr[q]
                        er = np.float32((np.int64(arg[q, face_c, 0]) + origin_r - gr) * dy)
                        mc = np.float32(np.int64(arg[q, face_c, 1]) - c0)
                        er2 = np.float32((np.int64(arg[q, face_r, 0]) + origin_r - gr) * dy)
                        mc2 = np.float32(np.int64(arg[q, face_r, 1]) - c0)
                        ee = er * er
                        ee2 = er2 * er2
                        end = min(hi, ((cell + 1) << lev) - n0)
                        for j in range(np.uint64(i), np.uint64(end)):
                            cell_h[j] = h32
                            cell_ee[j] = ee
                            cell_mc[j] = mc
                            cell_ee2[j] = ee2
                            cell_mc2[j] = mc2
                        i = end
                    h_s = cell_h[lo:hi]
                    ee_s = cell_ee[lo:hi]
                    mc_s = cell_mc[lo:hi]
                    ee2_s = cell_ee2[lo:hi]
                    mc2_s = cell_mc2[lo:hi]
                    zp_r = zp32[lo:hi]
                    jf_r = colf[lo:hi]
                    bm_r = bmax[lo:hi]
                    for j in range(np.uint64(hi - lo)):
                        dh = h_s[j] - zp_r[j]
                        fj = jf_r[j]
                        ec = (mc_s[j] - fj) * dx32
                        ec2 = (mc2_s[j] - fj) * dx32
                        da = ee_s[j] + ec * ec
                        db = ee2_s[j] + ec2 * ec2
                        # the larger tangent: the nearer point above P, the farther below
                        lt = da < db
                        dnear = da if lt else db
                        dfar = db if lt else da
                        d2 = dnear if dh >= np.float32(0.0) else dfar
                        t = dh * (zs32 / np.sqrt(d2))
                        bm_r[j] = t if t > bm_r[j] else bm_r[j]
            for i in range(ncol):
                out[a, r - r0, i] = bmax[i]


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def gradient(z, r, c, dxr, dy):
    """Gradient ``(dz/deast, dz/dnorth)`` at a valid pixel, z units per metre: central
    differences, one-sided where a neighbour is nodata (-inf) or outside, zero where both
    are (the horizon method's normal)."""
    rows, cols = z.shape
    ninf = -np.inf
    zc = z[r, c]
    zl = z[r, c - 1] if c > 0 else ninf
    zr = z[r, c + 1] if c + 1 < cols else ninf
    zu = z[r - 1, c] if r > 0 else ninf
    zd = z[r + 1, c] if r + 1 < rows else ninf
    gx = 0.0
    gy = 0.0
    if zl > ninf and zr > ninf:
        gx = (zr - zl) / (2.0 * dxr)
    elif zr > ninf:
        gx = (zr - zc) / dxr
    elif zl > ninf:
        gx = (zc - zl) / dxr
    if zu > ninf and zd > ninf:
        gy = (zu - zd) / (2.0 * dy)
    elif zu > ninf:
        gy = (zu - zc) / dy
    elif zd > ninf:
        gy = (zc - zd) / dy
    return gx, gy


@nb.njit(cache=True, nogil=True, error_model="numpy")
def sky_rows(z, zscale, dx_m, dy, tangents, r0, r_first, r1, c0, c1, sin_a, cos_a, tables,
             norm, total, last, out):
    """The shares of the azimuths ``sin_a, cos_a`` in S of the rows ``[r_first, r1)`` and
    columns ``[c0, c1)`` of ``z``, added to ``total[k, r - r0, c - c0]`` for each sky ``k`` of
    ``tables``; with ``last``, S (float32) into ``out`` (the sum over the flat plain's
    ``norm[k]`` and the normal's length).

    ``tangents[a, r - r0, c - c0]``: the horizon elevation tangents; ``tables[k, a, j, m]``
    for ``m = 0, 1, 2``: the sky's integrals over azimuth ``a``'s sector of ``L sin e cos e``,
    ``L cos^2 e sin(phi)`` and ``L cos^2 e cos(phi)`` from the elevation of grid node ``j``
    (``u = tan e / (1 + tan e)`` evenly spaced on [0, 1]) to the zenith; ``norm[k]`` the flat
    open plain's. Per azimuth, the lower limit is the highest of the horizon, the tangent
    plane and the horizontal; a sector's negative share (its tangent plane's cut-off taken
    at its middle azimuth) counts as 0.
    """
    nk = tables.shape[0]
    nd = sin_a.shape[0]
    top = tables.shape[2] - 1
    ncol = c1 - c0
    gx = np.empty(ncol)
    gy = np.empty(ncol)
    inv_n = np.empty(ncol)
    ftop = np.float64(top)
    for r in range(r_first, r1):
        dxr = dx_m[r]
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
        for k in range(nk):
            acc = total[k, r - r0]
            for a in range(nd):
                sa = sin_a[a]
                ca = cos_a[a]
                tab = tables[k, a]
                th = tangents[a, r - r0]
                for i in range(ncol):
                    t = np.float64(th[i])
                    s = gx[i] * sa + gy[i] * ca
                    t = s if s > t else t
                    t = t if t > 0.0 else 0.0
                    x = (t / (1.0 + t)) * ftop
                    j = min(int(x), top - 1)
                    f = x - j
                    t1 = tab[j, 0] + f * (tab[j + 1, 0] - tab[j, 0])
                    ts = tab[j, 1] + f * (tab[j + 1, 1] - tab[j, 1])
                    tc = tab[j, 2] + f * (tab[j + 1, 2] - tab[j, 2])
                    v = t1 - gx[i] * ts - gy[i] * tc
                    acc[i] += v if v > 0.0 else 0.0
            if last:
                for i in range(ncol):
                    out[k, r - r0, i] = np.float32(acc[i] * inv_n[i] / norm[k])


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
