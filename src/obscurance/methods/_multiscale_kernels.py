"""Compiled (numba) kernels of the multiscale method: the fused pass over the output pixels.

* every level's moment sums, tapered planes and filled pivots are in
  :mod:`obscurance.methods._tapered_kernels`, Φ's slopes per row in
  :mod:`obscurance.methods._phi_kernels`, the rows' exp in
  :mod:`obscurance.methods._exp_kernels`;
* :func:`evaluate` — for each output pixel: the near field's and every level's share of the
  hemisphere newly hidden in each direction (Ψ and its gradient by the bicubic Hermite
  patch), their weighted sum, and W = exp(−sum).

All levels' pivot grids are stored one after another in flat arrays; ``offsets[l]`` is where
level ``l`` starts and ``(py[l], px[l])`` its shape. Every value is computed by the same
operations in the same order whatever the window, so tiled output is bit-identical. Serial
and free of the GIL: the pipeline runs windows on worker threads.
"""

from __future__ import annotations

import math

import numpy as np
from .._jit import njit

from ._exp_kernels import exp_negative_row
from ._phi_kernels import phi_row
from ._patch_kernels import bspline_cubic, row_bspline, row_patches
from ._spline_kernels import hermite_interval

#: Pixels of a row whose running maxima (8 directions, float32) are updated together. Each
#: run costs every direction a call and slices of its arrays (their reference counts are
#: atomic); on a 1536² window the near field took about 45 % less CPU time in runs of 2048
#: than in runs of 256, whose maxima fitted in the L1 cache. No pixel's value depends on it.
CHUNK = 2048


@njit(cache=True, nogil=True, error_model="numpy")
def _level_pair(rise, grad_x, grad_y, cx, cy, hidden_a, hidden_b, gain, n_cols):
    """For a row's pixels: the share of the hemisphere a level's surface newly hides in the
    direction e = (cx, cy) and in −e — sin² of tan β = rise ± ∇L·e, raised to the running
    maxima ``hidden_a[q]`` and ``hidden_b[q]`` — added to ``gain[q]``; the maxima are
    updated (float32, eight pixels a vector instruction)."""
    zero = np.float32(0.0)
    one = np.float32(1.0)
    for q in range(np.uint64(0), np.uint64(n_cols)):
        along = grad_x[q] * cx + grad_y[q] * cy
        ta = max(rise[q] + along, zero)
        tb = max(rise[q] - along, zero)
        sa = max(ta * ta / (one + ta * ta), hidden_a[q])
        sb = max(tb * tb / (one + tb * tb), hidden_b[q])
        gain[q] += (sa - hidden_a[q]) + (sb - hidden_b[q])
        hidden_a[q] = sa
        hidden_b[q] = sb


@njit(cache=True, nogil=True, error_model="numpy")
def _far_pair(rise, grad_x, grad_y, cx, cy, far_ratio, far, n_cols):
    """For a row's pixels where P lies on or above a level's surface (``rise`` <= 0): the
    share its tangent plane hides at the far distance in e = (cx, cy) and in −e — sin² of
    tan β = ``far_ratio`` rise ± ∇L·e, of which at most one lies above P's tangent plane
    there — added to ``far[q]`` (0 where P lies below; float32, eight pixels a vector
    instruction)."""
    zero = np.float32(0.0)
    one = np.float32(1.0)
    for q in range(np.uint64(0), np.uint64(n_cols)):
        along = grad_x[q] * cx + grad_y[q] * cy
        t = max(rise[q] * far_ratio + abs(along), zero) if rise[q] <= zero else zero
        far[q] += t * t / (one + t * t)


@njit(cache=True, nogil=True, error_model="numpy")
def _near_hidden(dem, valid, r, c0, c1, phi, phi_x, phi_y, ox, oy, inv_length, hidden, gain):
    """Row ``r``, pixels c0:c1: the share of the hemisphere newly hidden by the neighbour at
    (row, column) offset (oy, ox) — sin² of its elevation above P's tangent plane (``phi``,
    ``phi_x``, ``phi_y``: P's height and slopes per pixel), raised to the running maximum
    ``hidden[q]`` — added to ``gain[q]``. A neighbour that is nodata or beyond the array
    hides nothing. Float32, eight pixels a vector instruction."""
    rows, cols = dem.shape
    n_cols = c1 - c0
    rr = r + oy
    if rr < 0 or rr >= rows:
        return
    qa = min(max(-ox - c0, 0), n_cols)
    qb = max(min(cols - ox - c0, n_cols), qa)
    row = dem[rr, c0 + ox + qa:c0 + ox + qb]
    good = valid[rr, c0 + ox + qa:c0 + ox + qb]
    h = hidden[qa:qb]
    g = gain[qa:qb]
    z = phi[qa:qb]
    zx = phi_x[qa:qb]
    zy = phi_y[qa:qb]
    shift_x = np.float32(ox)
    shift_y = np.float32(oy)
    scale = np.float32(inv_length)
    zero = np.float32(0.0)
    one = np.float32(1.0)
    for p in range(np.uint64(0), np.uint64(qb - qa)):
        zq = row[p]
        t = (zq - z[p] - zx[p] * shift_x - zy[p] * shift_y) * scale
        t = max(t, zero) if (good[p] and zq == zq) else zero
        tt = t * t
        share = max(tt / (one + tt), h[p])
        g[p] += share - h[p]
        h[p] = share


@njit(cache=True, nogil=True, error_model="numpy")
def _near_pair(dem, valid, r, c0, c1, at, phi, phi_x, phi_y, ox, oy, inv_length, hidden, ka,
               kb, gain):
    """:func:`_near_hidden` for the offsets (oy, ox) and (−oy, −ox) at once (opposite
    directions share P's loads), the running maxima in rows ``ka`` and ``kb`` of
    ``hidden``: the run of pixels whose two neighbours both lie in the array is done in one
    loop, the rest (next to the array's edge) one direction at a time. The row's arrays
    (``phi*``, ``hidden``, ``gain``) hold column c0 at index ``at``; the loop indexes them
    (unsigned) instead of slicing them, a slice's reference count being atomic."""
    rows, cols = dem.shape
    n_cols = c1 - c0
    if r + oy < 0 or r + oy >= rows or r - oy < 0 or r - oy >= rows:
        qa = qb = n_cols  # one direction at a time, everywhere
    else:
        reach = abs(ox)
        qa = min(max(reach - c0, 0), n_cols)
        qb = max(min(cols - reach - c0, n_cols), qa)
    for lo, hi in ((0, qa), (qb, n_cols)):
        if hi > lo:
            run = slice(at + lo, at + hi)
            _near_hidden(dem, valid, r, c0 + lo, c0 + hi, phi[run], phi_x[run], phi_y[run],
                         ox, oy, inv_length, hidden[ka, run], gain[run])
            _near_hidden(dem, valid, r, c0 + lo, c0 + hi, phi[run], phi_x[run], phi_y[run],
                         -ox, -oy, inv_length, hidden[kb, run], gain[run])
    if qb <= qa:
        return
    row_a = np.uint64(r + oy)
    row_b = np.uint64(r - oy)
    col_a = np.uint64(c0 + ox + qa)
    col_b = np.uint64(c0 - ox + qa)
    base = np.uint64(at + qa)
    dir_a = np.uint64(ka)
    dir_b = np.uint64(kb)
    shift_x = np.float32(ox)
    shift_y = np.float32(oy)
    scale = np.float32(inv_length)
    zero = np.float32(0.0)
    one = np.float32(1.0)
    for p in range(np.uint64(0), np.uint64(qb - qa)):
        q = base + p
        z = phi[q]
        slope = phi_x[q] * shift_x + phi_y[q] * shift_y
        za = dem[row_a, col_a + p]
        zb = dem[row_b, col_b + p]
        ta = (za - z - slope) * scale
        tb = (zb - z + slope) * scale
        ta = max(ta, zero) if (valid[row_a, col_a + p] and za == za) else zero
        tb = max(tb, zero) if (valid[row_b, col_b + p] and zb == zb) else zero
        ha = hidden[dir_a, q]
        hb = hidden[dir_b, q]
        sa = max(ta * ta / (one + ta * ta), ha)
        sb = max(tb * tb / (one + tb * tb), hb)
        gain[q] += (sa - ha) + (sb - hb)
        hidden[dir_a, q] = sa
        hidden[dir_b, q] = sb


@njit(cache=True, nogil=True)
def _column_intervals(lefts, nxs, c0, n_cols):
    """Per level and output column: the pivot interval and the position t in it, and per
    level the first and last interval a row's patches need."""
    levels = lefts.shape[0]
    col_t = np.empty((levels, n_cols))
    col_index = np.empty((levels, n_cols), dtype=np.int64)
    first = np.empty(levels, dtype=np.int64)
    last = np.empty(levels, dtype=np.int64)
    for lv in range(levels):
        for q in range(n_cols):
            i, t = hermite_interval(np.float64(c0 + q + lefts[lv]), nxs[lv])
            col_index[lv, q] = i
            col_t[lv, q] = t
        first[lv] = col_index[lv, 0] if n_cols else 0
        last[lv] = col_index[lv, n_cols - 1] + 1 if n_cols else -1
    return col_index, col_t, first, last


@njit(cache=True, nogil=True)
def _near_inverse_lengths(near_x, near_y, pixel_x, pixel_y):
    """1 / ground length of every near-field offset, shape (near steps, directions)."""
    n_near, n_dirs = near_x.shape
    inv_length = np.empty((n_near, n_dirs))
    for j in range(n_near):
        for k in range(n_dirs):
            inv_length[j, k] = 1.0 / math.hypot(near_x[j, k] * pixel_x,
                                                near_y[j, k] * pixel_y)
    return inv_length


@njit(cache=True, nogil=True, error_model="numpy")
def _near_field_row(dem, valid, r, c0, c1, phi32, phi32_x, phi32_y, near_x, near_y,
                    inv_length, d_rows, d_cols, near_axes_only, weights, hidden, gain,
                    exponent):
    """Row ``r``: every near step's weighted term added to ``exponent`` (the running maxima
    ``hidden`` raised), in runs of CHUNK pixels.
    Steps before ``near_axes_only`` look along the axes only."""
    n_near = near_x.shape[0]
    n_dirs = d_rows.shape[0]
    n_cols = c1 - c0
    inv_dirs = 1.0 / n_dirs
    axes = 0
    for k in range(n_dirs):
        if d_rows[k] == 0 or d_cols[k] == 0:
            axes += 1
    inv_axes = 1.0 / axes
    for ca in range(0, n_cols, CHUNK):
        cb = min(ca + CHUNK, n_cols)
        for j in range(n_near):
            gain[ca:cb] = 0.0
            axes_only = j < near_axes_only
            for k in range(n_dirs // 2):  # k and k + n_dirs / 2 are opposite
                if axes_only and d_rows[k] != 0 and d_cols[k] != 0:
                    continue
                _near_pair(dem, valid, r, c0 + ca, c0 + cb, ca, phi32, phi32_x, phi32_y,
                           near_x[j, k], near_y[j, k], inv_length[j, k], hidden,
                           k, k + n_dirs // 2, gain)
            w = weights[j] * (inv_axes if axes_only else inv_dirs)
            for q in range(ca, cb):
                exponent[q] += w * np.float64(gain[q])


@njit(cache=True, nogil=True, error_model="numpy")
def _level_row(col_index, ct, nx, smooth, n_pivots, a_v, a_x, a_yv, a_yx, a_c, a_k, phi, phi_x, phi_y,
               ok, inv_reach, inv_size, inv_px, inv_py, w_d, w_q, w_p, rise, grad_x,
               grad_y, cover, local):
    """One level along a row: per pixel the rise L / r and ∇L (float32, for the directions),
    the coverage c_l and the weighted local terms c_l (D, Q, T) where P lies below Ψ (0 where
    it lies above).

    Along a row, each pivot interval's patch (Hermite, or with ``smooth`` the cubic
    B-spline of the pivots' values; ``n_pivots`` columns of them) is a cubic in the position t
    within it: its coefficients
    are constants of the run of columns in the interval, so the run's loop is a few
    multiply-adds per pixel, free of branches and of negative indices (an unsigned counter),
    which lets LLVM vectorise it. Where Q and T are weighted 0, T and Q are not computed.
    """
    n_cols = col_index.shape[0]
    inv_n = 1.0 / nx
    # Q and T weighted 0 (the default's first level): c_l w_d D alone, the same value
    # (w_q Q + w_p T adds +0 to w_d D >= 0, T and Q being finite).
    depth_only = w_q == 0.0 and w_p == 0.0
    qa = 0
    while qa < n_cols:
        i = col_index[qa]
        qb = qa + 1
        while qb < n_cols and col_index[qb] == i:
            qb += 1
        if smooth:
            missing = (i < 1 or i + 2 >= n_pivots
                       or a_k[i - 1] * a_k[i] * a_k[i + 1] * a_k[i + 2] == 0.0)
        else:
            missing = a_k[i] * a_k[i + 1] == 0.0
        if missing:
            for q in range(np.uint64(qa), np.uint64(qb)):
                rise[q] = 0.0
                grad_x[q] = 0.0
                grad_y[q] = 0.0
                cover[q] = 0.0
                local[q] = 0.0
            qa = qb
            continue
        if smooth:
            v0, p1, p2, p3 = bspline_cubic(a_v, i)
            y0, q1, q2, q3 = bspline_cubic(a_yv, i)
            cc0, cc1, cc2, cc3 = bspline_cubic(a_c, i)
        else:
            # Ψ(t) = v0 h00 + v1 h01 + n x0 h10 + n x1 h11 as p0 + p1 t + p2 t² + p3 t³,
            # ∂Ψ/∂x = (p1 + 2 p2 t + 3 p3 t²) / n; ∂Ψ/∂y and the coverage likewise.
            v0, v1, x0, x1 = a_v[i], a_v[i + 1], a_x[i] * nx, a_x[i + 1] * nx
            p1 = x0
            p2 = 3.0 * (v1 - v0) - 2.0 * x0 - x1
            p3 = 2.0 * (v0 - v1) + x0 + x1
            y0, y1, yx0, yx1 = a_yv[i], a_yv[i + 1], a_yx[i] * nx, a_yx[i + 1] * nx
            q1 = yx0
            q2 = 3.0 * (y1 - y0) - 2.0 * yx0 - yx1
            q3 = 2.0 * (y0 - y1) + yx0 + yx1
            cc0 = a_c[i]
            cc1 = 0.0
            cc2 = 3.0 * (a_c[i + 1] - cc0)
            cc3 = -2.0 * (a_c[i + 1] - cc0)
        d1 = p1 * inv_n
        d2 = 2.0 * p2 * inv_n
        d3 = 3.0 * p3 * inv_n
        if depth_only:
            for q in range(np.uint64(qa), np.uint64(qb)):
                t = ct[q]
                psi = v0 + t * (p1 + t * (p2 + t * p3))
                psi_x = d1 + t * (d2 + t * d3)
                psi_y = y0 + t * (q1 + t * (q2 + t * q3))
                live = 1.0 if ok[q] else 0.0
                depth = psi - phi[q]
                weight = (cc0 + t * (cc1 + t * (cc2 + t * cc3))) * live
                rise[q] = depth * inv_reach * live
                grad_x[q] = (psi_x - phi_x[q]) * inv_px * live
                grad_y[q] = (psi_y - phi_y[q]) * inv_py * live
                cover[q] = weight
                d = max(depth, 0.0) * inv_size
                local[q] = weight * (w_d * d if depth > 0.0 else 0.0)
            qa = qb
            continue
        for q in range(np.uint64(qa), np.uint64(qb)):
            t = ct[q]
            psi = v0 + t * (p1 + t * (p2 + t * p3))
            psi_x = d1 + t * (d2 + t * d3)
            psi_y = y0 + t * (q1 + t * (q2 + t * q3))
            live = 1.0 if ok[q] else 0.0
            depth = psi - phi[q]
            gx = (psi_x - phi_x[q]) * inv_px * live
            gy = (psi_y - phi_y[q]) * inv_py * live
            weight = (cc0 + t * (cc1 + t * (cc2 + t * cc3))) * live
            rise[q] = depth * inv_reach * live
            grad_x[q] = gx
            grad_y[q] = gy
            cover[q] = weight
            g2 = gx * gx + gy * gy
            d = max(depth, 0.0) * inv_size
            dd = d * d
            one_g = 1.0 + g2
            one_d = 1.0 + dd
            inv = 1.0 / (one_g * one_d)
            tilt = g2 * one_d * inv
            sine2 = dd * one_g * inv
            below = w_d * d + w_q * sine2 + w_p * tilt
            local[q] = weight * below if depth > 0.0 else 0.0
        qa = qb


@njit(cache=True, nogil=True, error_model="numpy")
def _level_hidden_row(rise, grad_x, grad_y, cover, local, ex32, ey32, level_dirs, w_h,
                      hidden_needed, w_far, far_ratio, hidden, gain, far, exponent):
    """One level along a row, added to ``exponent`` in runs of CHUNK pixels: the share its
    surface newly hides, per direction of ``level_dirs`` and its opposite (the running maxima
    ``hidden`` raised; skipped unless ``hidden_needed``: its weight or a later level needs
    them), weighted by ``w_h`` and the coverage; the local terms; and (unless ``w_far`` is 0)
    where P lies on or above the surface, the mean share its tangent plane hides at the far
    distance (its rise ``far_ratio`` times ``rise``), weighted by ``w_far`` and the
    coverage."""
    n_cols = rise.shape[0]
    n_dirs = hidden.shape[0]
    inv_level_dirs = 1.0 / (2 * level_dirs.shape[0])  # each with its opposite
    w_far_mean = w_far * inv_level_dirs
    for ca in range(0, n_cols, CHUNK):
        cb = min(ca + CHUNK, n_cols)
        gain[ca:cb] = 0.0
        if hidden_needed:
            for k in level_dirs:  # with its opposite, k + n_dirs / 2
                _level_pair(rise[ca:cb], grad_x[ca:cb], grad_y[ca:cb], ex32[k], ey32[k],
                            hidden[k, ca:cb], hidden[k + n_dirs // 2, ca:cb],
                            gain[ca:cb], cb - ca)
        if w_far == 0.0:
            for q in range(ca, cb):
                exponent[q] += (w_h * (cover[q] * (np.float64(gain[q]) * inv_level_dirs))
                                + local[q])
            continue
        far[ca:cb] = 0.0
        for k in level_dirs:
            _far_pair(rise[ca:cb], grad_x[ca:cb], grad_y[ca:cb], ex32[k], ey32[k],
                      far_ratio, far[ca:cb], cb - ca)
        for q in range(ca, cb):
            exponent[q] += (w_h * (cover[q] * (np.float64(gain[q]) * inv_level_dirs))
                            + local[q] + w_far_mean * (cover[q] * np.float64(far[q])))


@njit(cache=True, nogil=True, error_model="numpy")
def evaluate(dem, valid, value, slope_x, slope_y, known, coverage, offsets, py, px,
             tops, lefts, nys, nxs, smooth, sizes, near_x, near_y, d_rows, d_cols, ex, ey, level_dirs,
             near_axes_only, distance, far_distance, weights, pixel_x, pixel_y, r0, r1, c0,
             c1):
    """W = exp(−Σ_j w_j F_j) for rows r0:r1 and columns c0:c1 of ``dem`` (float32, NaN
    where there is no data): the near steps' terms, then every level's five (``weights``
    in that order: per level the share newly hidden, D, Q, T below Ψ, the far share above
    Ψ). Near steps before ``near_axes_only`` look along the axes only. Near step j looks in
    direction k at the pixel offset (``near_y[j, k]`` rows, ``near_x[j, k]`` columns), and in
    direction k + n_dirs / 2 at its opposite.

    Per direction k (row, column steps ``d_rows[k]``, ``d_cols[k]``; ground unit vector
    ``ex[k]``, ``ey[k]``; k and k + n_dirs / 2 are opposite; the levels look along
    ``level_dirs`` and their opposites only), going outwards, each distance j raises the
    running maximum B_k of sin²β to max(sin²β_j, B_k) and adds the rise; F_j is the rises'
    mean over the directions looked along (times the level's coverage c_l for a level).
    Near step j: tan β = (z(P + offset) − z(P) − ∇Φ·offset) / |offset| on the ground.
    Level l: tan β = (Ψ_l − Φ) / (distance · sizes[l]) + ∇L_l · e, ∇ in ground units
    (``pixel_x``, ``pixel_y``: a pixel's ground size in z units), c_l the piece's valid
    fraction interpolated like Ψ's values; D = max(Ψ_l − Φ, 0) / sizes[l],
    Q = D² / (1 + D²), T = |∇L_l|² / (1 + |∇L_l|²) where P lies below Ψ_l (L_l > 0), and
    where it lies on or above it the far share: the mean over the level's directions of sin²
    of tan β = L_l / (far_distance · sizes[l]) + ∇L_l · e (no running maximum); each times
    c_l.
    Where a level's Ψ is undefined its terms are 0.

    Per row: Φ and its slopes (:func:`~._phi_kernels.phi_row`), the near field
    (:func:`_near_field_row`), then per level the patches' columns (:func:`_row_patches`),
    the surface's rise, gradient and local terms (:func:`_level_row`) and its hidden share
    (:func:`_level_hidden_row`).
    """
    levels = offsets.shape[0]
    n_near = near_x.shape[0]
    n_dirs = d_rows.shape[0]
    n_cols = c1 - c0
    out = np.empty((r1 - r0, n_cols), dtype=np.float32)
    col_index, col_t, first, last = _column_intervals(lefts, nxs, c0, n_cols)
    max_px = 0
    for lv in range(levels):
        max_px = max(max_px, px[lv])
    inv_length = _near_inverse_lengths(near_x, near_y, pixel_x, pixel_y)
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
    good = np.empty((3, n_cols + 2), dtype=np.bool_)
    exponent = np.empty(n_cols)
    gain = np.empty(n_cols, dtype=np.float32)
    far = np.empty(n_cols, dtype=np.float32)
    hidden = np.empty((n_dirs, n_cols), dtype=np.float32)
    phi32 = np.empty(n_cols, dtype=np.float32)
    phi32_x = np.empty(n_cols, dtype=np.float32)
    phi32_y = np.empty(n_cols, dtype=np.float32)
    rise = np.zeros(n_cols, dtype=np.float32)
    grad_x = np.zeros(n_cols, dtype=np.float32)
    grad_y = np.zeros(n_cols, dtype=np.float32)
    ex32 = ex.astype(np.float32)
    ey32 = ey.astype(np.float32)
    cover = np.zeros(n_cols)
    local = np.zeros(n_cols)
    exp_scaled = np.empty(n_cols)
    exp_bits = np.empty(n_cols)
    exp_risky = np.empty(n_cols, dtype=np.bool_)
    inv_px = 1.0 / pixel_x
    inv_py = 1.0 / pixel_y
    for r in range(r0, r1):
        phi_row(dem, valid, r, c0, c1, phi, phi_x, phi_y, ok, phi32, phi32_x, phi32_y, good)
        exponent[:] = 0.0
        hidden[:, :] = 0.0
        _near_field_row(dem, valid, r, c0, c1, phi32, phi32_x, phi32_y, near_x, near_y,
                        inv_length, d_rows, d_cols, near_axes_only, weights, hidden, gain,
                        exponent)
        for lv in range(levels):
            if smooth[lv]:
                row_bspline(r, tops[lv], nys[lv], offsets[lv], px[lv], py[lv], first[lv],
                             last[lv], value, coverage, known, a_v, a_yv, a_c, a_k)
            else:
                row_patches(r, tops[lv], nys[lv], offsets[lv], px[lv], first[lv], last[lv],
                             value, slope_y, slope_x, known, coverage, a_v, a_x, a_yv, a_yx,
                             a_c, a_k)
            first_term = n_near + 5 * lv
            _level_row(col_index[lv], col_t[lv], np.float64(nxs[lv]), smooth[lv], px[lv], a_v, a_x,
                       a_yv, a_yx, a_c, a_k, phi, phi_x, phi_y, ok, 1.0 / (distance * sizes[lv]),
                       1.0 / sizes[lv], inv_px, inv_py, weights[first_term + 1],
                       weights[first_term + 2], weights[first_term + 3], rise, grad_x,
                       grad_y, cover, local)
            hidden_needed = lv + 1 < levels or weights[first_term] != 0.0
            _level_hidden_row(rise, grad_x, grad_y, cover, local, ex32, ey32, level_dirs,
                              weights[first_term], hidden_needed, weights[first_term + 4],
                              np.float32(distance / far_distance), hidden, gain, far,
                              exponent)
        exp_negative_row(exponent, ok, out[r - r0], exp_scaled, exp_bits, exp_risky)
    return out
