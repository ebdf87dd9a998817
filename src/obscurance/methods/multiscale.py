"""Multi-scale spline obscurance: the **multiscale** method (ours, not the paper's).

The paper's heuristic darkens a point by its depth L = Ψ − Φ below *one* smooth surface Ψ
(bicubic Hermite through the least-squares planes of square pieces of one size). Fitted to the
obscurance integral (the horizon method) on real DEMs it reaches Pearson r ≈ 0.5–0.7 at best:
one piece size sees one scale of relief, and a depth alone ignores that the surface at P may be
*tilted* against Ψ, so that part of P's hemisphere looks into the smoothed terrain.

This method uses several piece sizes ``s_i`` (the paper's Ψ_i for each, from
:func:`~obscurance.methods.spline.spline_pivots` and
:func:`~obscurance.methods.spline.spline_depth`) and two terms per size:

* depth, relative to the piece: ``max(L_i, 0) / s_i`` (an angle-like, scale-free depth);
* tilt: ``T_i = |∇L_i|² / (1 + |∇L_i|²)``, with ∇ in ground units (metres per metre).
  ∇L_i = ∇Ψ_i − ∇Φ, so ``|∇L_i|`` is the tangent of the angle between P's tangent plane and
  Ψ_i's (exactly so where Ψ_i is level); T_i is its squared sine, and the cosine-weighted share
  of P's hemisphere below a plane tilted by θ is (1 − cos θ)/2 ≈ sin²θ / 4.

    W = exp(−κ Σ_i max(L_i, 0) / s_i − β Σ_i T_i)

A plane (any tilt) gives L_i = 0 and ∇L_i = 0, hence W = 1, as the integral does. Points in
pits and valleys (L_i > 0) and on slopes steeper or gentler than the smoothed terrain darken.

Decisions
---------
Pieces
    ``base × 2^i`` pixels for i = 0 … n−1 (default five sizes S/8 … 2S, with S the ground
    scale), so every piece size divides the largest: one lattice (the largest piece) serves
    all, and each size's pieces start at global multiples of its own size (each sub-surface is
    the spline method's, anchored by ``lattice_origin``).
Gradient
    Central differences of L_i in ground units (``pixel_x``, ``pixel_y``: the ground pixel in
    the DEM's vertical unit, constant over the raster; for a geographic DEM, at its centre
    latitude like the piece size); one-sided where a neighbour is nodata or outside the array,
    zero where both are.
Locality
    The halo is the largest piece's (three pieces) plus one pixel for the gradient; tiled
    output is bit-identical to untiled.
Defaults
    κ and β were fitted by least squares of W against the horizon method with its defaults
    (k = 1/S, radius 3S, 16 directions) on four real DEMs of 1 m, 30 m and 3" pixels pooled
    (see the README, "Calibration"): κ = 0.185, β = 0.070.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .spline import SplineParams, spline_depth, spline_pivots

#: Default number of piece sizes (base × 1, 2, 4, 8, 16).
DEFAULT_LEVELS = 5
#: Default smallest piece, relative to the ground scale S (so the largest is 2 S).
DEFAULT_BASE_PER_SCALE = 1.0 / 8.0
#: Default κ: weight of the relative depths max(L_i, 0) / s_i (fitted, see the module doc).
DEFAULT_DEPTH_WEIGHT = 0.185
#: Default β: weight of the tilt terms T_i (fitted, see the module doc).
DEFAULT_TILT_WEIGHT = 0.070


@dataclass(frozen=True)
class MultiscaleParams:
    """Parameters of the multiscale method, in pixels and DEM vertical units.

    Attributes
    ----------
    base_x, base_y : int
        The smallest piece in pixels (>= 2); piece i is ``base * 2**i``.
    levels : int
        Number of piece sizes (>= 1).
    pixel_x, pixel_y : float
        Ground size of a pixel in the DEM's vertical unit (for slopes and relative depths).
    depth_weight : float
        κ (>= 0), dimensionless.
    tilt_weight : float
        β (>= 0), dimensionless.
    """

    base_x: int
    base_y: int
    levels: int
    pixel_x: float
    pixel_y: float
    depth_weight: float = DEFAULT_DEPTH_WEIGHT
    tilt_weight: float = DEFAULT_TILT_WEIGHT

    def __post_init__(self) -> None:
        if self.base_x < 2 or self.base_y < 2:
            raise ValueError("pieces must be at least 2 pixels on each side")
        if self.levels < 1:
            raise ValueError("at least one piece size")
        for name in ("pixel_x", "pixel_y"):
            value = getattr(self, name)
            if not (value > 0 and np.isfinite(value)):
                raise ValueError(f"{name} must be positive")
        for name in ("depth_weight", "tilt_weight"):
            value = getattr(self, name)
            if not (value >= 0 and np.isfinite(value)):
                raise ValueError(f"{name} must be a finite number >= 0")

    def pieces(self) -> list[SplineParams]:
        """The spline sub-methods (C = 0, k unused), smallest first."""
        return [SplineParams(self.base_x << i, self.base_y << i, 0.0, 0.0)
                for i in range(self.levels)]

    def piece_sizes(self) -> list[float]:
        """Ground edge of each piece (geometric mean of its sides) in the DEM's vertical unit."""
        return [float(np.sqrt(p.piece_x * self.pixel_x * p.piece_y * self.pixel_y))
                for p in self.pieces()]


def multiscale_halo(params: MultiscaleParams) -> tuple[int, int]:
    """Context (x, y) in pixels: three of the largest pieces, plus one pixel for gradients."""
    largest = params.pieces()[-1]
    return 3 * largest.piece_x + 1, 3 * largest.piece_y + 1


def multiscale_lattice(params: MultiscaleParams) -> tuple[int, int]:
    """The period (x, y) of read windows: the largest piece (a multiple of every piece)."""
    largest = params.pieces()[-1]
    return largest.piece_x, largest.piece_y


def _gradient_norm2(depth: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """|∇depth|² by central differences (one-sided next to NaN or the edge, 0 if isolated)."""

    def along(a: np.ndarray, step: float) -> np.ndarray:
        # Differences along the last axis.
        pad = np.full(a.shape[:-1] + (1,), np.nan)
        prev = np.concatenate([pad, a[..., :-1]], axis=-1)
        nxt = np.concatenate([a[..., 1:], pad], axis=-1)
        have_prev, have_next = np.isfinite(prev), np.isfinite(nxt)
        central = (nxt - prev) / (2.0 * step)
        forward = (nxt - a) / step
        backward = (a - prev) / step
        out = np.where(have_prev & have_next, central,
                       np.where(have_next, forward, np.where(have_prev, backward, 0.0)))
        return np.where(np.isfinite(a), out, np.nan)

    gx = along(depth, dx)
    gy = along(depth.T, dy).T
    return gx * gx + gy * gy


def multiscale_terms(dem: np.ndarray, params: MultiscaleParams, valid: np.ndarray | None = None,
                     lattice_origin: tuple[int, int] = (0, 0),
                     crop: tuple[slice, slice] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The two sums of the method for ``dem[crop]``: ``Σ max(L_i, 0) / s_i`` and ``Σ T_i``.

    Parameters are those of :func:`multiscale_obscurance`. Returns float64 arrays, NaN where
    there is no data. ``W = exp(-κ A - β B)``; calibration fits κ and β to them.
    """
    dem = np.asarray(dem)
    if dem.ndim != 2:
        raise ValueError("dem must be a 2-D array")
    rows, cols = dem.shape
    crop = crop or (slice(0, rows), slice(0, cols))
    r0, r1, _ = crop[0].indices(rows)
    c0, c1, _ = crop[1].indices(cols)
    # One more pixel around the crop, for the gradient.
    g0, g1 = max(r0 - 1, 0), min(r1 + 1, rows)
    h0, h1 = max(c0 - 1, 0), min(c1 + 1, cols)
    inner = (slice(r0 - g0, r0 - g0 + (r1 - r0)), slice(c0 - h0, c0 - h0 + (c1 - c0)))
    depth_sum = np.zeros((r1 - r0, c1 - c0))
    tilt_sum = np.zeros((r1 - r0, c1 - c0))
    mask = np.isfinite(dem[r0:r1, c0:c1])
    if valid is not None:
        mask &= valid[r0:r1, c0:c1].astype(bool, copy=False)
    if not mask.any():
        nan = np.full(depth_sum.shape, np.nan)
        return nan, nan.copy()
    for piece, size in zip(params.pieces(), params.piece_sizes()):
        pivots = spline_pivots(dem, valid, piece, lattice_origin)
        depth = spline_depth(dem, valid, pivots, piece, (slice(g0, g1), slice(h0, h1)))
        depth_sum += np.maximum(depth[inner], 0.0) / size
        grad2 = _gradient_norm2(depth, params.pixel_x, params.pixel_y)[inner]
        tilt_sum += grad2 / (1.0 + grad2)
    nan = np.where(mask, 0.0, np.nan)
    return depth_sum + nan, tilt_sum + nan


def multiscale_obscurance(dem: np.ndarray, params: MultiscaleParams,
                          valid: np.ndarray | None = None,
                          lattice_origin: tuple[int, int] = (0, 0),
                          crop: tuple[slice, slice] | None = None) -> np.ndarray:
    """Obscurance W of a DEM array by the multiscale method.

    Parameters
    ----------
    dem : ndarray, shape (rows, cols)
        Heights in one vertical unit. NaN counts as nodata. Not modified.
    params : MultiscaleParams
    valid : ndarray of bool, optional
        False where the DEM has no data (in addition to NaN). Not modified.
    lattice_origin : (int, int)
        Global (row, column) of ``dem[0, 0]`` on the piece lattice (see
        :func:`~obscurance.methods.spline.spline_obscurance`).
    crop : (slice, slice), optional
        Return W only for ``dem[crop]``.

    Returns
    -------
    ndarray of float32
        W in (0, 1]; NaN where the DEM has no data.
    """
    depth_sum, tilt_sum = multiscale_terms(dem, params, valid, lattice_origin, crop)
    w = np.exp(-params.depth_weight * depth_sum - params.tilt_weight * tilt_sum)
    return w.astype(np.float32)
