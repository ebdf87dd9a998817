"""Compiled (numba) kernels of the multiscale method: Φ and its slopes along a row.

* :func:`phi_slopes` — per pixel: Φ (the height), ∂Φ/∂x and ∂Φ/∂y by central differences
  (one-sided next to nodata or the array's edge, 0 where both neighbours are missing) and
  whether the pixel is valid; pixel by pixel, with the branches as they read;
* :func:`phi_row` — the same values by the same operations, the pixels away from the
  array's edge in one loop free of branches (which LLVM vectorises), and their float32
  copies for the near field.

:func:`~obscurance.methods._multiscale_kernels.evaluate` calls :func:`phi_row` per row.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit


@njit(cache=True, nogil=True)
def phi_slopes(dem, valid, r, c0, c1, phi, phi_x, phi_y, ok):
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


@njit(cache=True, nogil=True)
def good_row(dem, valid, r, c0, c1, good):
    """``good[q]``: whether pixel (r, c0 + q) is valid and finite, for c0 <= c < c1."""
    heights = dem[r, c0:c1]
    known = valid[r, c0:c1]
    for q in range(np.uint64(0), np.uint64(c1 - c0)):
        z = heights[q]
        good[q] = known[q] and z - z == 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def phi_row(dem, valid, r, c0, c1, phi, phi_x, phi_y, ok, phi32, phi32_x, phi32_y, good):
    """:func:`phi_slopes` (the same values, by the same operations) and their float32
    copies (``phi32*``), with the pixels away from the array's edge in one branch-free loop
    over the validity of rows r - 1, r, r + 1 (``good``, shape (3, n + 2), for columns
    c0 - 1 .. c1)."""
    rows, cols = dem.shape
    n_cols = c1 - c0
    if r < 1 or r + 1 >= rows:
        phi_slopes(dem, valid, r, c0, c1, phi, phi_x, phi_y, ok)
    else:
        lo = 1 if c0 < 1 else 0  # pixels in the loop: both column neighbours in the array
        hi = n_cols - 1 if c1 + 1 > cols else n_cols
        if lo > 0:
            phi_slopes(dem, valid, r, c0, c0 + lo, phi[:lo], phi_x[:lo], phi_y[:lo], ok[:lo])
        if hi < n_cols:
            phi_slopes(dem, valid, r, c0 + hi, c1, phi[hi:], phi_x[hi:], phi_y[hi:], ok[hi:])
        if hi > lo:
            a, b = c0 + lo - 1, c0 + hi + 1
            good_row(dem, valid, r - 1, a, b, good[0])
            good_row(dem, valid, r, a, b, good[1])
            good_row(dem, valid, r + 1, a, b, good[2])
            n_run = hi - lo
            up, here, down = good[0, 1:n_run + 1], good[1, 1:n_run + 1], good[2, 1:n_run + 1]
            here_l, here_r = good[1, :n_run], good[1, 2:n_run + 2]
            z_run = dem[r, c0 + lo:c0 + hi]
            z_l_run = dem[r, c0 + lo - 1:c0 + hi - 1]
            z_r_run = dem[r, c0 + lo + 1:c0 + hi + 1]
            z_u_run = dem[r - 1, c0 + lo:c0 + hi]
            z_d_run = dem[r + 1, c0 + lo:c0 + hi]
            ok_run, phi_run = ok[lo:hi], phi[lo:hi]
            phi_x_run, phi_y_run = phi_x[lo:hi], phi_y[lo:hi]
            for p in range(np.uint64(0), np.uint64(n_run)):
                z = np.float64(z_run[p])
                z_l = np.float64(z_l_run[p])
                z_r = np.float64(z_r_run[p])
                z_u = np.float64(z_u_run[p])
                z_d = np.float64(z_d_run[p])
                left, right = here_l[p], here_r[p]
                sx = ((z_r - z_l) * 0.5 if left and right
                      else (z_r - z if right else (z - z_l if left else 0.0)))
                sy = ((z_d - z_u) * 0.5 if up[p] and down[p]
                      else (z_d - z if down[p] else (z - z_u if up[p] else 0.0)))
                g = here[p]
                ok_run[p] = g
                phi_run[p] = z if g else 0.0
                phi_x_run[p] = sx if g else 0.0
                phi_y_run[p] = sy if g else 0.0
    for q in range(n_cols):
        phi32[q] = dem[r, c0 + q] if ok[q] else 0.0
        phi32_x[q] = phi_x[q]
        phi32_y[q] = phi_y[q]
