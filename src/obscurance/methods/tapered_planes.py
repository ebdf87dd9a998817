"""Tapered least-squares planes of pieces: the multiscale method's pivots (numpy reference).

The paper fits a plane to each square piece alone: a box filter sampled on the piece lattice.
On smooth round relief (a hill, a crater rim) such pivots, and the Hermite surface through
them, change with where the relief lies on the lattice, and the shading shows the lattice's
square pattern (lobes along the axes). The multiscale method fits each piece's plane to the
piece *and its 8 neighbours*, weighted by a separable taper of :data:`TAPS` per axis (the
piece 1/2, the pieces beside it 1/4, so 1/4 the piece, 1/8 those beside, 1/16 the corners),
which makes the sampled surface nearly band-limited at the lattice's spacing. A plane is still
reproduced exactly (any weights fit a plane exactly), and a quadratic z = a x² + b y² is
lifted by a Var_w(u) + b Var_w(v) with the taper's variances (:func:`taper_variance`).

The compiled kernels (:mod:`obscurance.methods._tapered_kernels`) compute the same from the
pieces' moment sums.
"""

from __future__ import annotations

import numpy as np

from .spline import SplineParams

#: Weights of a piece's neighbours along one axis (the piece in the middle); they sum to 1.
TAPS = (0.25, 0.5, 0.25)
#: The wider taper of the multiscale method's smooth level (pieces two away each side).
WIDE_TAPS = (1 / 9, 2 / 9, 3 / 9, 2 / 9, 1 / 9)


def taper_variance(n: int, taps: tuple[float, ...] = TAPS) -> float:
    """Weighted variance of pixel-centre offsets along one axis, over a piece of ``n`` pixels
    and its neighbours, under ``taps`` (the box's (n² − 1) / 12 plus the pieces' own
    spread)."""
    half = len(taps) // 2
    return (n * n - 1) / 12.0 + sum(t * ((a - half) * n) ** 2 for a, t in enumerate(taps))


def _shift_moments(c: np.ndarray, du: float, dv: float) -> np.ndarray:
    """Moment sums (…, 9) moved to a centre ``du`` columns and ``dv`` rows away."""
    n, s1, s2, s6 = c[..., 0], c[..., 1], c[..., 2], c[..., 6]
    return np.stack([n, s1 + du * n, s2 + dv * n,
                     c[..., 3] + 2 * du * s1 + du * du * n,
                     c[..., 4] + 2 * dv * s2 + dv * dv * n,
                     c[..., 5] + du * s2 + dv * s1 + du * dv * n,
                     s6, c[..., 7] + du * s6, c[..., 8] + dv * s6], axis=-1)


def tapered_fit(z: np.ndarray, m: np.ndarray, params: SplineParams, min_count: float,
                min_det: float, taps: tuple[float, ...] = TAPS) -> tuple[np.ndarray, ...]:
    """Tapered least-squares plane of each piece of a lattice-aligned array.

    Parameters
    ----------
    z : ndarray of float64, shape (Py*piece_y, Px*piece_x)
        Heights, zero where invalid.
    m : ndarray of bool, same shape
        Valid pixels.
    params : SplineParams
        The piece size.
    min_count, min_det : float
        A plane is usable with at least ``min_count`` weighted pixels whose positions have a
        weighted covariance determinant of at least ``min_det``.
    taps : tuple of float
        The taper per axis (odd length, summing to 1): :data:`TAPS` by default.

    Returns
    -------
    value, slope_x, slope_y : ndarray of float64, shape (Py, Px)
        The plane at the piece's centre and its slopes (z per pixel).
    usable : ndarray of bool
    coverage : ndarray of float64
        The weighted valid fraction (1 where the piece and its neighbours are whole).
    """
    ny, nx = params.piece_y, params.piece_x
    py, px = z.shape[0] // ny, z.shape[1] // nx
    du = np.arange(nx, dtype=np.float64) + 0.5 - nx / 2.0
    dv = np.arange(ny, dtype=np.float64) + 0.5 - ny / 2.0
    z4 = z.reshape(py, ny, px, nx)
    m4 = m.reshape(py, ny, px, nx).astype(np.float64)
    u, v = du[None, None, None, :], dv[None, :, None, None]
    own = np.stack([(m4 * f).sum(axis=(1, 3)) for f in (1.0, u, v, u * u, v * v, u * v)]
                   + [(z4 * f).sum(axis=(1, 3)) for f in (1.0, u, v)], axis=-1)
    half = len(taps) // 2
    padded = np.zeros((py + 2 * half, px + 2 * half, 9))
    padded[half:half + py, half:half + px] = own
    acc = np.zeros((py, px, 9))
    for a, ta in enumerate(taps):
        for b, tb in enumerate(taps):
            acc += ta * tb * _shift_moments(padded[a:a + py, b:b + px],
                                            (b - half) * nx, (a - half) * ny)
    s1, sx, sy, sxx, syy, sxy, sz, sxz, syz = np.moveaxis(acc, -1, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mu_x, mu_y, z_mean = sx / s1, sy / s1, sz / s1
        cxx = sxx / s1 - mu_x * mu_x
        cyy = syy / s1 - mu_y * mu_y
        cxy = sxy / s1 - mu_x * mu_y
        det = cxx * cyy - cxy * cxy
        czx = sxz / s1 - mu_x * z_mean
        czy = syz / s1 - mu_y * z_mean
        gx = (czx * cyy - czy * cxy) / det
        gy = (cxx * czy - cxy * czx) / det
    usable = (s1 >= min_count) & (det >= min_det)
    value = np.where(usable, z_mean - gx * mu_x - gy * mu_y, 0.0)
    return (value, np.where(usable, gx, 0.0), np.where(usable, gy, 0.0), usable,
            acc[..., 0] / float(nx * ny))
