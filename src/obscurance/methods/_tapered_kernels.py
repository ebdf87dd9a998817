"""Compiled (numba) kernels of the multiscale method's pieces: moments, tapered planes, pivots.

* :func:`piece_moments` — one pass over the read window: the nine least-squares moment sums
  of every piece of the smallest size (u, v from the piece's centre);
* :func:`coarser_moments` — a piece of size 2n is four pieces of size n: each coarser level's
  sums come from the finer level's (shifted to the parent's centre), never from the pixels;
* :func:`fill_pivots` — missing pivots filled from their usable 8-neighbours (two rounds);
* :func:`tapered_planes` — each piece's plane fitted to its own pixels and its 8
  neighbours', weighted by :data:`~obscurance.methods.tapered_planes.TAPS` (a separable
  (1, 2, 1) / 4 taper per axis, piece by piece), from the pieces' moment sums.

The plane of a piece alone is a box filter sampled on the piece lattice: on smooth round
relief its pivots (and the Hermite surface through them) differ with where the relief lies on
the lattice, which draws the lattice's square pattern (lobes along the axes) into the shading.
The taper reaches one piece further each way and weighs the pieces beside it by half and
those at its corners by a quarter, so the sampled surface is nearly band-limited at the
lattice's spacing. Every sum is taken in a fixed order whatever the window, so tiled output
is bit-identical.
"""

from __future__ import annotations

import math

import numpy as np
from .._jit import njit

from ._spline_kernels import plane_from_sums

#: Moment sums per piece: count, Σu, Σv, Σu², Σv², Σuv, Σz, Σzu, Σzv (u, v from the centre).
N_MOMENTS = 9
#: The largest piece side whose sums of 1, u, v, u², v², u v are exact in any order.
EXACT_PIECE = 2048


@njit(cache=True, nogil=True)
def piece_moments(dem, valid, top, left, ny, nx, py, px):
    """Moment sums (py, px, 9) of the pieces of ``ny`` × ``nx`` pixels: piece ``(j, i)``
    covers array rows ``[j*ny - top, (j+1)*ny - top)`` and columns ``[i*nx - left,
    (i+1)*nx - left)``; u, v are pixel-centre offsets from the piece's centre. Pixels that
    are not valid or not finite are left out.

    Each piece's sums of z, z u and z v are taken pixel by pixel in row-major order; along
    a row of a piece they are held in registers. The sums of 1, u, v, u², v², u v are sums
    of multiples of 1/4 below 2^42 for pieces up to :data:`EXACT_PIECE` pixels a side, exact
    in any order: a row adds its count, Σu and Σu², and v times them. Larger pieces go pixel
    by pixel (:func:`piece_moments_pixelwise`); both give the same sums.
    """
    if nx > EXACT_PIECE or ny > EXACT_PIECE:
        return piece_moments_pixelwise(dem, valid, top, left, ny, nx, py, px)
    rows, cols = dem.shape
    out = np.zeros((py, px, N_MOMENTS))
    half_x = nx / 2.0
    half_y = ny / 2.0
    for r in range(rows):
        j = (r + top) // ny
        if j < 0 or j >= py:
            continue
        v = (r + top - j * ny) + 0.5 - half_y
        heights = dem[r]
        known = valid[r]
        for i in range(max(left // nx, 0), min((cols - 1 + left) // nx, px - 1) + 1):
            ca = max(i * nx - left, 0)
            cb = min((i + 1) * nx - left, cols)
            s = out[j, i]
            count = 0.0
            sum_u = 0.0
            sum_uu = 0.0
            sum_z = s[6]
            sum_zu = s[7]
            sum_zv = s[8]
            for c in range(ca, cb):
                if not known[c]:
                    continue
                z = np.float64(heights[c])
                if not math.isfinite(z):
                    continue
                u = (c + left - i * nx) + 0.5 - half_x
                count += 1.0
                sum_u += u
                sum_uu += u * u
                sum_z += z
                sum_zu += z * u
                sum_zv += z * v
            s[0] += count
            s[1] += sum_u
            s[2] += v * count
            s[3] += sum_uu
            s[4] += v * v * count
            s[5] += v * sum_u
            s[6] = sum_z
            s[7] = sum_zu
            s[8] = sum_zv
    return out


@njit(cache=True, nogil=True)
def piece_moments_pixelwise(dem, valid, top, left, ny, nx, py, px):
    """:func:`piece_moments` pixel by pixel, each sum in memory (for pieces larger than
    :data:`EXACT_PIECE`)."""
    rows, cols = dem.shape
    out = np.zeros((py, px, N_MOMENTS))
    half_x = nx / 2.0
    half_y = ny / 2.0
    col_piece = np.empty(cols, dtype=np.int64)
    col_u = np.empty(cols)
    for c in range(cols):
        i = (c + left) // nx
        col_piece[c] = i
        col_u[c] = (c + left - i * nx) + 0.5 - half_x
    for r in range(rows):
        j = (r + top) // ny
        if j < 0 or j >= py:
            continue
        v = (r + top - j * ny) + 0.5 - half_y
        for c in range(cols):
            if not valid[r, c]:
                continue
            z = np.float64(dem[r, c])
            if not math.isfinite(z):
                continue
            i = col_piece[c]
            if i < 0 or i >= px:
                continue
            s = out[j, i]
            u = col_u[c]
            s[0] += 1.0
            s[1] += u
            s[2] += v
            s[3] += u * u
            s[4] += v * v
            s[5] += u * v
            s[6] += z
            s[7] += z * u
            s[8] += z * v
    return out


@njit(cache=True, nogil=True)
def tapered_planes(m, taps, ny, nx, min_count, min_det, value, slope_x, slope_y, usable,
                   coverage):
    """Each piece's plane from the moment sums ``m`` (py, px, 9) of itself and its
    neighbours, neighbour (a, b) weighted by ``taps[a + 1] * taps[b + 1]`` and its moments
    moved to the piece's centre (it lies ``a * ny`` rows and ``b * nx`` columns from it).

    Writes value (at the centre), slope_x, slope_y (z per pixel), usable (``min_count``
    weighted pixels, a weighted covariance determinant of their positions >= ``min_det``)
    and coverage (the weighted valid fraction: 1 where the piece and its neighbours are
    whole, with taps that sum to 1) into the flat arrays, row-major.
    """
    py, px = m.shape[0], m.shape[1]
    area = float(nx * ny)
    half = taps.shape[0] // 2
    acc = np.zeros(N_MOMENTS)
    for j in range(py):
        for i in range(px):
            acc[:] = 0.0
            for a in range(-half, half + 1):
                jj = j + a
                if jj < 0 or jj >= py:
                    continue
                dv = a * ny
                for b in range(-half, half + 1):
                    ii = i + b
                    if ii < 0 or ii >= px:
                        continue
                    c = m[jj, ii]
                    n = c[0]
                    if n == 0.0:
                        continue
                    w = taps[a + half] * taps[b + half]
                    du = b * nx
                    acc[0] += w * n
                    acc[1] += w * (c[1] + du * n)
                    acc[2] += w * (c[2] + dv * n)
                    acc[3] += w * (c[3] + 2.0 * du * c[1] + du * du * n)
                    acc[4] += w * (c[4] + 2.0 * dv * c[2] + dv * dv * n)
                    acc[5] += w * (c[5] + du * c[2] + dv * c[1] + du * dv * n)
                    acc[6] += w * c[6]
                    acc[7] += w * (c[7] + du * c[6])
                    acc[8] += w * (c[8] + dv * c[6])
            k = j * px + i
            coverage[k] = acc[0] / area
            ok, level, gx, gy = plane_from_sums(acc[0], acc[1], acc[2], acc[3], acc[4],
                                                acc[5], acc[6], acc[7], acc[8], min_count,
                                                min_det)
            value[k] = level
            slope_x[k] = gx
            slope_y[k] = gy
            usable[k] = ok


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
