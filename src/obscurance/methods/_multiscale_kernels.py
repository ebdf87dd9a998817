"""Compiled (numba) kernels of the multiscale method: moments, planes, pivots, one fused pass.

* :func:`finest_level` — one pass over the read window, one row of the smallest pieces at a
  time: their nine least-squares moment sums, their planes, and their parents' sums;
* :func:`coarser_moments` — a piece of size 2n is four pieces of size n: each coarser level's
  sums come from the finer level's (shifted to the parent's centre), never from the pixels;
* :func:`planes` — each piece's plane (value, slopes at its centre), whether it is usable and
  its valid fraction, from its sums (the same formulas and thresholds as the spline method);
* :func:`fill_pivots` — missing pivots filled from their usable 8-neighbours (two rounds);
* :func:`evaluate` — for each output pixel and every level: Ψ and its gradient by the
  bicubic Hermite patch, the depth and tilt terms, their weighted sum, and W = exp(−sum).

All levels' pivot grids are stored one after another in flat arrays; ``offsets[l]`` is where
level ``l`` starts and ``(py[l], px[l])`` its shape. Every value is computed by the same
operations in the same order whatever the window, so tiled output is bit-identical. Serial
and free of the GIL: the pipeline runs windows on worker threads.
"""

from __future__ import annotations

import math

import numpy as np
from .._jit import njit

from ._spline_kernels import hermite_interval, plane_from_sums

#: Moment sums per piece: count, Σu, Σv, Σu², Σv², Σuv, Σz, Σzu, Σzv (u, v from the centre).
N_MOMENTS = 9


@njit(cache=True, nogil=True)
def finest_level(dem, valid, top, left, ny, nx, py, px, min_count, min_det, value, slope_x,
                 slope_y, usable, coverage, shift_y, shift_x, py_parent, px_parent):
    """The smallest pieces in one pass over the pixels, one row of pieces at a time: their
    planes (as :func:`planes` writes them) and their parents' moment sums.

    Piece ``(j, i)`` covers array rows ``[j*ny - top, (j+1)*ny - top)`` and columns
    ``[i*nx - left, (i+1)*nx - left)``; u, v are pixel-centre offsets from the piece's centre.
    The same sums in the same order as summing every piece, then :func:`planes`, then
    :func:`coarser_moments`, without holding the smallest pieces' sums: a row of them at a
    time. Returns the parents' sums (``py_parent``, ``px_parent``, 9).
    """
    rows, cols = dem.shape
    parent = np.zeros((py_parent, px_parent, N_MOMENTS))
    row_sums = np.zeros((1, px, N_MOMENTS))
    half_x = nx / 2.0
    half_y = ny / 2.0
    area = float(nx * ny)
    col_piece = np.empty(cols, dtype=np.int64)
    col_u = np.empty(cols)
    for c in range(cols):
        i = (c + left) // nx
        col_piece[c] = i
        col_u[c] = (c + left - i * nx) + 0.5 - half_x
    for j in range(py):
        row_sums[:] = 0.0
        for r in range(max(j * ny - top, 0), min((j + 1) * ny - top, rows)):
            v = (r + top - j * ny) + 0.5 - half_y
            for c in range(cols):
                if not valid[r, c]:
                    continue
                z = np.float64(dem[r, c])
                if not math.isfinite(z):
                    continue
                i = col_piece[c]
                u = col_u[c]
                row_sums[0, i, 0] += 1.0
                row_sums[0, i, 1] += u
                row_sums[0, i, 2] += v
                row_sums[0, i, 3] += u * u
                row_sums[0, i, 4] += v * v
                row_sums[0, i, 5] += u * v
                row_sums[0, i, 6] += z
                row_sums[0, i, 7] += z * u
                row_sums[0, i, 8] += z * v
        planes(row_sums, area, min_count, min_det, value[j * px:(j + 1) * px],
               slope_x[j * px:(j + 1) * px], slope_y[j * px:(j + 1) * px],
               usable[j * px:(j + 1) * px], coverage[j * px:(j + 1) * px])
        # Into the parents, in the order coarser_moments adds children: row a, then column b.
        jj = (j - shift_y) // 2
        a = (j - shift_y) - 2 * jj
        if jj < 0 or jj >= py_parent:
            continue
        dv = (a - 0.5) * ny
        for i in range(px):
            ii = (i - shift_x) // 2
            b = (i - shift_x) - 2 * ii
            if ii < 0 or ii >= px_parent:
                continue
            n = row_sums[0, i, 0]
            if n == 0.0:
                continue
            du = (b - 0.5) * nx
            c1, c2, c6 = row_sums[0, i, 1], row_sums[0, i, 2], row_sums[0, i, 6]
            parent[jj, ii, 0] += n
            parent[jj, ii, 1] += c1 + du * n
            parent[jj, ii, 2] += c2 + dv * n
            parent[jj, ii, 3] += row_sums[0, i, 3] + 2.0 * du * c1 + du * du * n
            parent[jj, ii, 4] += row_sums[0, i, 4] + 2.0 * dv * c2 + dv * dv * n
            parent[jj, ii, 5] += row_sums[0, i, 5] + du * c2 + dv * c1 + du * dv * n
            parent[jj, ii, 6] += c6
            parent[jj, ii, 7] += row_sums[0, i, 7] + du * c6
            parent[jj, ii, 8] += row_sums[0, i, 8] + dv * c6
    return parent


@njit(cache=True, nogil=True)
def coarser_moments(fine, shift_y, shift_x, ny_fine, nx_fine, py, px):
    """Sums of the pieces twice the size: parent ``(J, I)`` holds fine pieces ``(2J + a +
    shift_y, 2I + b + shift_x)`` for a, b in {0, 1}; fine pieces outside the grid are empty.

    The children's moments are moved to the parent's centre: a child's centre is
    ``(a - 0.5) * ny_fine`` rows and ``(b - 0.5) * nx_fine`` columns from it.
    """
    fy, fx = fine.shape[0], fine.shape[1]
    m = np.zeros((py, px, N_MOMENTS))
    for jj in range(py):
        for ii in range(px):
            s = m[jj, ii]
            for a in range(2):
                j = 2 * jj + a + shift_y
                if j < 0 or j >= fy:
                    continue
                dv = (a - 0.5) * ny_fine
                for b in range(2):
                    i = 2 * ii + b + shift_x
                    if i < 0 or i >= fx:
                        continue
                    du = (b - 0.5) * nx_fine
                    c = fine[j, i]
                    n = c[0]
                    if n == 0.0:
                        continue
                    s[0] += n
                    s[1] += c[1] + du * n
                    s[2] += c[2] + dv * n
                    s[3] += c[3] + 2.0 * du * c[1] + du * du * n
                    s[4] += c[4] + 2.0 * dv * c[2] + dv * dv * n
                    s[5] += c[5] + du * c[2] + dv * c[1] + du * dv * n
                    s[6] += c[6]
                    s[7] += c[7] + du * c[6]
                    s[8] += c[8] + dv * c[6]
    return m


@njit(cache=True, nogil=True)
def planes(m, area, min_count, min_det, value, slope_x, slope_y, usable, coverage):
    """Each piece's least-squares plane from its sums (as the spline method fits it).

    Writes value (at the centre), slope_x, slope_y (z per pixel), usable and coverage (the
    valid fraction of the piece's ``area`` pixels) into the given flat arrays, row-major.
    """
    py, px = m.shape[0], m.shape[1]
    for j in range(py):
        for i in range(px):
            k = j * px + i
            s = m[j, i]
            s1 = s[0]
            coverage[k] = s1 / area
            ok, level, gx, gy = plane_from_sums(s1, s[1], s[2], s[3], s[4], s[5], s[6], s[7],
                                                s[8], min_count, min_det)
            value[k] = level
            slope_x[k] = gx
            slope_y[k] = gy
            usable[k] = ok


@njit(cache=True, nogil=True)
def fill_pivots(value, slope_x, slope_y, known, py, px, ny, nx, passes):
    """Fill missing pivots (in place) from their known 8-neighbours' planes, ``passes`` times.

    Each round uses the pivots known before it: the mean of the neighbours' planes
    extrapolated to the pivot's centre, and the mean of their slopes.
    """
    fill_v = np.zeros(py * px)
    fill_x = np.zeros(py * px)
    fill_y = np.zeros(py * px)
    fill = np.zeros(py * px, dtype=np.bool_)
    for _ in range(passes):
        any_new = False
        for j in range(py):
            for i in range(px):
                k = j * px + i
                fill[k] = False
                if known[k]:
                    continue
                acc_v = 0.0
                acc_x = 0.0
                acc_y = 0.0
                count = 0.0
                for dj in range(-1, 2):
                    jj = j + dj
                    if jj < 0 or jj >= py:
                        continue
                    for di in range(-1, 2):
                        ii = i + di
                        if (dj == 0 and di == 0) or ii < 0 or ii >= px:
                            continue
                        q = jj * px + ii
                        if not known[q]:
                            continue
                        acc_v += value[q] - slope_x[q] * (di * nx) - slope_y[q] * (dj * ny)
                        acc_x += slope_x[q]
                        acc_y += slope_y[q]
                        count += 1.0
                if count > 0.0:
                    fill[k] = True
                    fill_v[k] = acc_v / count
                    fill_x[k] = acc_x / count
                    fill_y[k] = acc_y / count
                    any_new = True
        if not any_new:
            break
        for k in range(py * px):
            if fill[k]:
                value[k] = fill_v[k]
                slope_x[k] = fill_x[k]
                slope_y[k] = fill_y[k]
                known[k] = True


@njit(cache=True, nogil=True)
def _hermite(x, n):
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
def _phi_slopes(dem, valid, r, c0, c1, phi, phi_x, phi_y, ok):
    """Row ``r``, columns c0:c1: Φ, its slopes per pixel (central differences, one-sided next
    to nodata or the array's edge, 0 where both neighbours are missing) and validity."""
    rows, cols = dem.shape
    for c in range(c0, c1):
        q = c - c0
        z = np.float64(dem[r, c])
        good = valid[r, c] and math.isfinite(z)
        ok[q] = good
        phi[q] = z if good else 0.0
        phi_x[q] = 0.0
        phi_y[q] = 0.0
        if not good:
            continue
        left = c > 0 and valid[r, c - 1] and math.isfinite(dem[r, c - 1])
        right = c + 1 < cols and valid[r, c + 1] and math.isfinite(dem[r, c + 1])
        if left and right:
            phi_x[q] = (np.float64(dem[r, c + 1]) - np.float64(dem[r, c - 1])) * 0.5
        elif right:
            phi_x[q] = np.float64(dem[r, c + 1]) - z
        elif left:
            phi_x[q] = z - np.float64(dem[r, c - 1])
        up = r > 0 and valid[r - 1, c] and math.isfinite(dem[r - 1, c])
        down = r + 1 < rows and valid[r + 1, c] and math.isfinite(dem[r + 1, c])
        if up and down:
            phi_y[q] = (np.float64(dem[r + 1, c]) - np.float64(dem[r - 1, c])) * 0.5
        elif down:
            phi_y[q] = np.float64(dem[r + 1, c]) - z
        elif up:
            phi_y[q] = z - np.float64(dem[r - 1, c])


@njit(cache=True, nogil=True, error_model="numpy")
def evaluate(dem, valid, value, slope_x, slope_y, known, coverage, offsets, py, px,
             tops, lefts, nys, nxs, sizes, weights, pixel_x, pixel_y, r0, r1, c0, c1):
    """W = exp(−Σ_l c_l (w_d D + w_q Q + w_p T [L>0] + w_m T [L<=0])) for rows r0:r1 and
    columns c0:c1 of ``dem`` (float32, NaN where there is no data).

    Per level l: L = Ψ_l − Φ (z units), D = max(L, 0) / sizes[l], Q = D² / (1 + D²),
    T = |∇L|² / (1 + |∇L|²) with ∇ in ground units (``pixel_x``, ``pixel_y``: a pixel's ground
    size in z units), c_l the piece's valid fraction interpolated like Ψ's values;
    ``weights[l]`` = (w_d, w_q, w_p, w_m). Where a level's Ψ is undefined its terms are 0.

    Along a row, each pivot interval's Hermite patch is a cubic in the position t within it:
    its coefficients are constants of the run of columns in the interval, so the run's loop
    is a few multiply-adds per pixel and level, free of branches and of negative indices
    (an unsigned counter), which lets LLVM vectorise it.
    """
    levels = offsets.shape[0]
    n_cols = c1 - c0
    out = np.empty((r1 - r0, n_cols), dtype=np.float32)
    col_t = np.empty((levels, n_cols))
    col_index = np.empty((levels, n_cols), dtype=np.int64)
    first = np.empty(levels, dtype=np.int64)
    last = np.empty(levels, dtype=np.int64)
    max_px = 0
    for lv in range(levels):
        max_px = max(max_px, px[lv])
        for q in range(n_cols):
            i, t = hermite_interval(np.float64(c0 + q + lefts[lv]), nxs[lv])
            col_index[lv, q] = i
            col_t[lv, q] = t
        first[lv] = col_index[lv, 0] if n_cols else 0
        last[lv] = col_index[lv, n_cols - 1] + 1 if n_cols else -1
    a_v = np.zeros(max_px)
    a_x = np.zeros(max_px)
    a_yv = np.zeros(max_px)
    a_yx = np.zeros(max_px)
    a_c = np.zeros(max_px)
    a_k = np.zeros(max_px)
    phi = np.empty(n_cols)
    phi_x = np.empty(n_cols)
    phi_y = np.empty(n_cols)
    ok = np.empty(n_cols, dtype=np.bool_)
    exponent = np.empty(n_cols)
    inv_px = 1.0 / pixel_x
    inv_py = 1.0 / pixel_y
    for r in range(r0, r1):
        _phi_slopes(dem, valid, r, c0, c1, phi, phi_x, phi_y, ok)
        exponent[:] = 0.0
        for lv in range(levels):
            j, s00, s01, s10, s11, e00, e01, e10, e11 = _hermite(np.float64(r + tops[lv]),
                                                                  nys[lv])
            base = offsets[lv]
            n = px[lv]
            for i in range(first[lv], last[lv] + 1):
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
            w_d = weights[lv, 0]
            w_q = weights[lv, 1]
            w_p = weights[lv, 2]
            w_m = weights[lv, 3]
            inv_size = 1.0 / sizes[lv]
            nx = np.float64(nxs[lv])
            inv_n = 1.0 / nx
            ct = col_t[lv]
            qa = 0
            while qa < n_cols:
                i = col_index[lv, qa]
                qb = qa + 1
                while qb < n_cols and col_index[lv, qb] == i:
                    qb += 1
                if a_k[i] * a_k[i + 1] == 0.0:
                    qa = qb
                    continue
                # Ψ(t) = v0 h00 + v1 h01 + n x0 h10 + n x1 h11 as p0 + p1 t + p2 t² + p3 t³,
                # ∂Ψ/∂x = (p1 + 2 p2 t + 3 p3 t²) / n; ∂Ψ/∂y and the coverage likewise.
                v0, v1, x0, x1 = a_v[i], a_v[i + 1], a_x[i] * nx, a_x[i + 1] * nx
                p1 = x0
                p2 = 3.0 * (v1 - v0) - 2.0 * x0 - x1
                p3 = 2.0 * (v0 - v1) + x0 + x1
                d1 = p1 * inv_n
                d2 = 2.0 * p2 * inv_n
                d3 = 3.0 * p3 * inv_n
                y0, y1, yx0, yx1 = a_yv[i], a_yv[i + 1], a_yx[i] * nx, a_yx[i + 1] * nx
                q1 = yx0
                q2 = 3.0 * (y1 - y0) - 2.0 * yx0 - yx1
                q3 = 2.0 * (y0 - y1) + yx0 + yx1
                cc0 = a_c[i]
                cc2 = 3.0 * (a_c[i + 1] - cc0)
                cc3 = -2.0 * (a_c[i + 1] - cc0)
                for q in range(np.uint64(qa), np.uint64(qb)):
                    t = ct[q]
                    psi = v0 + t * (p1 + t * (p2 + t * p3))
                    psi_x = d1 + t * (d2 + t * d3)
                    psi_y = y0 + t * (q1 + t * (q2 + t * q3))
                    weight = cc0 + t * t * (cc2 + t * cc3)
                    depth = psi - phi[q]
                    gx = (psi_x - phi_x[q]) * inv_px
                    gy = (psi_y - phi_y[q]) * inv_py
                    g2 = gx * gx + gy * gy
                    d = max(depth, 0.0) * inv_size
                    dd = d * d
                    one_g = 1.0 + g2
                    one_d = 1.0 + dd
                    inv = 1.0 / (one_g * one_d)
                    tilt = g2 * one_d * inv
                    sine2 = dd * one_g * inv
                    below = w_d * d + w_q * sine2 + w_p * tilt
                    above = w_m * tilt
                    exponent[q] += weight * (below if depth > 0.0 else above)
                qa = qb
        for q in range(n_cols):
            out[r - r0, q] = math.exp(-exponent[q]) if ok[q] else np.nan
    return out
