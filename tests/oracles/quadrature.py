r"""Brute-force quadrature of the obscurance integral, from the paper's definition.

A. V. Smal, *Illumination model for landscapes* (after Zhukov et al.):

.. math::

    W(P) = \frac{1}{\pi} \int_{\omega \cdot n > 0} \rho(L(P, \omega)) \cos\theta \, d\omega,
    \qquad \rho(L) = 1 - e^{-kL},

with :math:`\theta` the angle between :math:`\omega` and the surface normal :math:`n` at
:math:`P` and :math:`L` the 3-D distance from :math:`P` to the first intersection of the ray
with the terrain. This module evaluates it directly, with nothing taken from the package's
kernels (no azimuth/elevation-tangent parametrisation, no closed-form band weights, no
projected-solid-angle normaliser):

* **terrain**: the bilinear interpolant of the DEM's pixel centres (heights times
  ``z_to_m``, in metres), defined on ``0 <= row <= rows-1``, ``0 <= col <= cols-1``; a point
  whose bilinear stencil touches a nodata pixel is "no terrain" (nodata never occludes);
* **normal**: :math:`n \propto (-z_e, -z_n, 1)` from central differences of the pixel
  heights in ground units (east = increasing column, north = decreasing row), the
  convention of the package's README;
* **directions**: the cosine-weighted hemisphere about :math:`n`, mapped from the unit
  square (Malley's method: a point of the unit disk of the tangent plane, uniform in area,
  lifted to the hemisphere); :math:`(1/\pi) \cos\theta\, d\omega` is then the uniform
  measure of the square, so W is the *mean* of :math:`\rho` over an ``n_u x n_v`` midpoint
  grid of the square;
* **rays**: marched from P in steps of ``step_px`` pixels of *horizontal* ground distance up
  to ``radius_m``; the first step where the ray is on or below the terrain holds a hit,
  found by bisection between that step and the one before (to 1e-6 of a step). A ray that leaves the raster or reaches
  the radius is unobstructed (:math:`\rho = 1`).

Accuracy (of the reference itself): the midpoint rule on the square converges like the
cell size where :math:`\rho` jumps (the horizon), with errors of both signs along the
horizon; the march misses a crest by at most ``step_px`` of ground distance. The tests
quote their tolerance for the budget they need; :func:`reference_error_estimate` gives the
change from doubling the grid and halving the step, an a-posteriori estimate.
"""

from __future__ import annotations

import numpy as np

__all__ = ["hemisphere_directions", "reference_obscurance", "reference_error_estimate",
           "surface_normal"]


def surface_normal(z_m: np.ndarray, row: int, col: int, dx_m: float, dy_m: float
                   ) -> np.ndarray:
    """Unit normal (east, north, up) at pixel ``(row, col)``: central differences of the
    heights (metres) in ground units; ``(row, col)`` must be an interior pixel."""
    rows, cols = z_m.shape
    if not (0 < row < rows - 1 and 0 < col < cols - 1):
        raise ValueError("the reference needs an interior pixel for its central differences")
    z_e = (z_m[row, col + 1] - z_m[row, col - 1]) / (2.0 * dx_m)
    z_n = (z_m[row - 1, col] - z_m[row + 1, col]) / (2.0 * dy_m)
    n = np.array([-z_e, -z_n, 1.0])
    return n / np.linalg.norm(n)


def hemisphere_directions(normal: np.ndarray, n_u: int, n_v: int) -> np.ndarray:
    """Unit directions (east, north, up), shape ``(n_u * n_v, 3)``, equally weighted for the
    cosine-weighted hemisphere about ``normal`` (midpoints of an ``n_u x n_v`` grid of the
    unit square: radius squared of the disk point, and its angle)."""
    n = np.asarray(normal, dtype=np.float64)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    u = (np.arange(n_u) + 0.5) / n_u
    v = (np.arange(n_v) + 0.5) / n_v
    uu, vv = np.meshgrid(u, v, indexing="ij")
    r = np.sqrt(uu).ravel()
    psi = 2.0 * np.pi * vv.ravel()
    a, b, c = r * np.cos(psi), r * np.sin(psi), np.sqrt(1.0 - uu.ravel())
    return a[:, None] * t1 + b[:, None] * t2 + c[:, None] * n


def _bilinear(z: np.ndarray, ok: np.ndarray, row: np.ndarray, col: np.ndarray) -> np.ndarray:
    """Bilinear terrain at fractional (row, col) inside the raster; -inf where the stencil
    touches nodata (no terrain: never above a ray)."""
    rows, cols = z.shape
    r0 = np.clip(np.floor(row).astype(np.int64), 0, rows - 2)
    c0 = np.clip(np.floor(col).astype(np.int64), 0, cols - 2)
    fr = row - r0
    fc = col - c0
    z00, z01 = z[r0, c0], z[r0, c0 + 1]
    z10, z11 = z[r0 + 1, c0], z[r0 + 1, c0 + 1]
    h = (z00 * (1 - fr) * (1 - fc) + z01 * (1 - fr) * fc + z10 * fr * (1 - fc) + z11 * fr * fc)
    good = ok[r0, c0] & ok[r0, c0 + 1] & ok[r0 + 1, c0] & ok[r0 + 1, c0 + 1]
    return np.where(good, h, -np.inf)


#: Bisections of a march step that holds a hit: the hit to 2**-20 of a step.
_BISECTIONS = 20


def reference_obscurance(dem: np.ndarray, dx_m: float, dy_m: float, points, radius_m: float,
                         decay_per_m: float, z_to_m: float = 1.0, valid: np.ndarray | None = None,
                         n_u: int = 64, n_v: int = 256, step_px: float = 0.25) -> np.ndarray:
    """W at each ``(row, col)`` of ``points`` by brute-force quadrature (module docstring).

    Parameters
    ----------
    dem : numpy.ndarray
        Heights, in units of ``1 / z_to_m`` metres.
    dx_m, dy_m : float
        Ground width and height of a pixel, metres.
    points : iterable of (int, int)
        Interior pixels at which to evaluate W.
    radius_m : float
        Horizontal search radius, metres.
    decay_per_m : float
        k of rho(L) = 1 - exp(-k L), per metre (0: every hit counts fully, rho = 0).
    valid : numpy.ndarray, optional
        False marks nodata (never occludes).
    n_u, n_v : int
        Midpoint grid of the unit square (radius squared x angle of the disk point).
    step_px : float
        March step, in pixels of the smaller ground pixel side.

    Returns
    -------
    numpy.ndarray
        float64 W, one per point.
    """
    z = np.asarray(dem, dtype=np.float64) * float(z_to_m)
    ok = np.isfinite(z) if valid is None else (np.asarray(valid, bool) & np.isfinite(z))
    z = np.where(ok, z, 0.0)
    rows, cols = z.shape
    step = float(step_px) * min(dx_m, dy_m)
    n_steps = int(np.floor(radius_m / step))
    out = []
    for row, col in points:
        if not ok[row, col]:
            raise ValueError("the reference is evaluated at valid pixels only")
        omega = hemisphere_directions(surface_normal(z, row, col, dx_m, dy_m), n_u, n_v)
        horiz = np.hypot(omega[:, 0], omega[:, 1])
        steep = horiz < 1e-12  # straight up: nothing above P to hit
        horiz = np.where(steep, 1.0, horiz)
        east, north, up = omega[:, 0] / horiz, omega[:, 1] / horiz, omega[:, 2] / horiz
        z0 = z[row, col]
        hit_d = np.full(omega.shape[0], np.inf)  # horizontal distance of the first hit
        alive = ~steep
        for k in range(1, n_steps + 1):
            d = k * step
            rr = row - d * north / dy_m
            cc = col + d * east / dx_m
            inside = (rr >= 0) & (rr <= rows - 1) & (cc >= 0) & (cc <= cols - 1)
            alive &= inside
            if not alive.any():
                break
            idx = np.flatnonzero(alive)
            gap = z0 + d * up[idx] - _bilinear(z, ok, rr[idx], cc[idx])
            hit = gap <= 0.0
            if hit.any():
                h = idx[hit]
                lo = np.full(h.size, d - step)  # above (or on) the terrain, or no terrain
                hi = np.full(h.size, d)  # on or below it
                for _ in range(_BISECTIONS):
                    mid = 0.5 * (lo + hi)
                    below = (z0 + mid * up[h] - _bilinear(z, ok, row - mid * north[h] / dy_m,
                                                          col + mid * east[h] / dx_m)) <= 0.0
                    hi = np.where(below, mid, hi)
                    lo = np.where(below, lo, mid)
                hit_d[h] = hi
                alive[h] = False
        length = hit_d / horiz  # 3-D distance along the unit direction
        rho = np.where(np.isfinite(length), 1.0 - np.exp(-decay_per_m * np.where(
            np.isfinite(length), length, 0.0)), 1.0)
        out.append(rho.mean())
    return np.asarray(out)


def reference_error_estimate(dem: np.ndarray, dx_m: float, dy_m: float, points, radius_m: float,
                             decay_per_m: float, **kw) -> np.ndarray:
    """|W(grid, step) - W(2 x grid, step / 2)| at each point: an a-posteriori estimate of the
    reference's own quadrature error at ``(n_u, n_v, step_px)``."""
    n_u, n_v, step_px = kw.pop("n_u", 64), kw.pop("n_v", 256), kw.pop("step_px", 0.25)
    coarse = reference_obscurance(dem, dx_m, dy_m, points, radius_m, decay_per_m, n_u=n_u,
                                  n_v=n_v, step_px=step_px, **kw)
    fine = reference_obscurance(dem, dx_m, dy_m, points, radius_m, decay_per_m, n_u=2 * n_u,
                                n_v=2 * n_v, step_px=step_px / 2, **kw)
    return np.abs(coarse - fine)
