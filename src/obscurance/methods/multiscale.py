"""Multi-scale spline obscurance: the **multiscale** method (ours, the default).

The paper's heuristic darkens a point by its depth L = Ψ − Φ below *one* smooth surface Ψ
(bicubic Hermite through the least-squares planes of square pieces of one size). Fitted to the
obscurance integral (the horizon method) on real DEMs it reaches Pearson r ≈ 0.5–0.7 at best:
one piece size sees one scale of relief, and a depth alone ignores that the surface at P may be
*tilted* against Ψ, so that part of P's hemisphere looks into the smoothed terrain.

This method estimates, in each of the grid's 8 directions (its axes and diagonals), how high
the horizon rises above P's tangent plane at a few distances, and counts the cosine-weighted
share of the hemisphere each distance newly hides (for a horizon at elevation β above the
tangent plane that share is sin²β, and tan β ↦ sin²β = tan²β / (1 + tan²β)):

* **near field**, the DEM itself: at steps of ``near`` pixels (by default S/16, S/8, S/4
  with S the ground scale: 2, 4, 8 px), the neighbour's height above P's tangent plane
  (P's height plus ∇Φ, by central differences) over its ground distance, tan β_j (along
  the diagonals at the step over √2, so that every direction looks about as far);
* **far field**, smooth surfaces Ψ_l of the scales ``s_l = base × 2^l`` (by default two
  levels, S and 2S: the Hermite patch through the tapered planes of the pieces of S, and the
  cubic B-spline of planes of the same pieces tapered wider) seen from P as a surface at a distance ``r_l = DISTANCE × s_l``:
  tan β_l = L_l / r_l + ∇L_l · e, with ∇L_l = ∇Ψ_l − ∇Φ in ground units and e the direction
  (Ψ_l rises above P's tangent plane by L_l + r ∇L_l · e at distance r along e).

Going outwards, a distance hides what rises above every nearer one: with B the running
maximum of sin²β over the nearer distances in direction e, distance j adds
``max(sin²β_j, B) − B``. Its average over the 8 directions is the term F_j. Each level also
keeps the terms of the previous multiscale model, which the fit still uses on DEMs with
small rasters and long slopes: its relative depth ``D_l = max(L_l, 0) / s_l``,
``Q_l = D_l² / (1 + D_l²)`` and, where P lies below Ψ_l, the tilt
``T_l = |∇L_l|² / (1 + |∇L_l|²)``; where P lies on or above Ψ_l, the *far share* ``G_l``
stands for the tilt: the mean over the 8 directions of sin²β with
tan β = L_l / (FAR_DISTANCE × s_l) + ∇L_l · e (Ψ_l's tangent plane seen a piece away, without
the running maximum). A crest high above Ψ_l sees over it (G_l = 0, as the integral has it),
where the tilt alone darkened it, steeply across the crest; on a rough slope (L_l small) G_l
is about T_l / 4. A level's terms are
multiplied by ``c_l``, the valid fraction of the pieces around P (interpolated like Ψ's
values): beyond the raster's edge or in a void there is nothing to occlude, as the integral
has it. With fixed weights (the integral's ρ(L) = 1 − exp(−kL) counts a nearer hit as
darker, and the fit finds the weights of the shares falling with distance),

    W = exp(−Σ_j w_j F_j − Σ_l c_l (a_l D_l + b_l Q_l + p_l T_l [L_l > 0]
                                     + m_l G_l [L_l ≤ 0]))

The weights are fixed constants fitted to the horizon integral (its defaults) on real DEMs
and scored leave-one-DEM-out (see the README, "Calibration"); nothing is fitted at run time.
A plane (any tilt) hides nothing at any distance (every neighbour lies on the tangent plane,
L_l = 0 and ∇L_l = 0, so every term is 0), hence W = 1, as the integral does.

Decisions
---------
Pieces and lattice
    Level 0 goes through its own pieces' pivots (a Hermite patch); every later level through
    the pivots of the pieces of the level before, tapered (1, 2, 3, 2, 1) / 9, as their cubic
    B-spline (:mod:`obscurance.methods.multiscale_params`): the Hermite patch through pivots
    a piece apart is bound to their lattice, the B-spline of pivots at half the level's scale
    nearly free of it. The largest piece fitted is the lattice of the read windows; pieces
    start at global multiples of their size, as in the spline method.
Planes
    Each piece's plane is fitted to the piece and its 8 neighbours, weighted (1, 2, 1) / 4
    per axis (:mod:`obscurance.methods.tapered_planes`): the plane of a piece alone is a box
    filter sampled on the lattice, and drew the lattice into the rings of round landforms.
    A piece of size 2n is four pieces of size n: the compiled kernel sums the least-squares
    moments once over the pixels for the smallest pieces and builds each coarser level from
    the finer one's sums. Usability thresholds (on the weighted sums) and the filling of
    missing pivots are the spline method's (:mod:`obscurance.methods.spline`).
Gradients
    ∇Ψ_l from the Hermite patch or the B-spline analytically; ∇Φ by central differences, one-sided next to
    nodata or the window's edge, zero where both neighbours are missing. Ground units:
    ``pixel_x``, ``pixel_y`` are a pixel's ground size in the DEM's vertical unit (for a
    geographic DEM, at its centre latitude, like the piece size).
Near field
    A neighbour that is nodata or beyond the array hides nothing (rays leaving the data are
    open, as in the integral). Steps in pixels per axis (``near_x``, ``near_y``), so a
    diagonal step goes ``near_x`` columns and ``near_y`` rows.
Locality
    A pixel depends on pieces within four pieces of a Hermite level (its patch's pivots, two
    rounds of filling, the taper's neighbours) or six of a smooth level's lattice (the
    B-spline's pivots two away, two rounds of filling, the wide taper's two), 6 S by default,
    and on pixels within the largest near step: the halo is the larger (both cover ∇Φ's one
    pixel); tiled output is bit-identical to untiled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from rasterio.windows import Window

from .spline import (FILL_PASSES, SplineParams, fill_missing_pivots, lattice_geometry,
                     min_spread_det, min_valid_count, pad_to_lattice, valid_mask)
from .tapered_planes import tapered_fit

from .multiscale_params import (  # noqa: F401 - re-exported: the method's public names
    DEFAULT_LEVELS, DEFAULT_BASE_PER_SCALE, DEFAULT_NEAR_PER_SCALE, LEVEL_TERMS,
    NEAR_AXES_ONLY, PIECES_OF_HALO, SMOOTH_PIECES_OF_HALO, SMOOTH_FROM, DISTANCE, FAR_DISTANCE,
    DIRECTIONS, LEVEL_DIRECTIONS, DEFAULT_WEIGHTS, LEFT_OUT_TERMS, left_out_terms,
    near_offsets, near_steps, MultiscaleParams, multiscale_halo, multiscale_lattice)


def _crop_bounds(shape: tuple[int, int], crop: tuple[slice, slice] | None
                 ) -> tuple[int, int, int, int]:
    rows, cols = shape
    crop = crop or (slice(0, rows), slice(0, cols))
    r0, r1, _ = crop[0].indices(rows)
    c0, c1, _ = crop[1].indices(cols)
    return r0, r1, c0, c1


# ------------------------------------------------------------------- numpy reference
def _hermite_with_derivatives(offsets: np.ndarray, n: int) -> tuple[np.ndarray, ...]:
    """Interval index, Hermite weights (h00, h01, n h10, n h11) and their d/dx per pixel."""
    x = offsets + 0.5 - n / 2.0
    index = np.floor(x / n).astype(np.intp)
    t = (x - index * n) / n
    t2, t3 = t * t, t * t * t
    weights = (2 * t3 - 3 * t2 + 1, -2 * t3 + 3 * t2, (t3 - 2 * t2 + t) * n, (t3 - t2) * n)
    slopes = ((6 * t2 - 6 * t) / n, (-6 * t2 + 6 * t) / n, 3 * t2 - 4 * t + 1, 3 * t2 - 2 * t)
    return (index,) + weights + slopes


def _phi_gradient(dem: np.ndarray, mask: np.ndarray, axis: int) -> np.ndarray:
    """dΦ per pixel along ``axis``: central, one-sided next to nodata or the edge, else 0."""
    z = np.where(mask, dem.astype(np.float64), np.nan)
    pad = [(0, 0), (0, 0)]
    pad[axis] = (1, 1)
    zp = np.pad(z, pad, constant_values=np.nan)
    take = (lambda a, b: zp[a:b, :]) if axis == 0 else (lambda a, b: zp[:, a:b])
    n = z.shape[axis]
    prev, nxt = take(0, n), take(2, n + 2)
    have_prev, have_next = np.isfinite(prev), np.isfinite(nxt)
    with np.errstate(invalid="ignore"):
        out = np.where(have_prev & have_next, (nxt - prev) * 0.5,
                       np.where(have_next, nxt - z, np.where(have_prev, z - prev, 0.0)))
    return out


def _hidden_share(tangent: np.ndarray, before: np.ndarray) -> np.ndarray:
    """sin² of the elevation whose tangent is ``tangent`` (0 below the tangent plane), raised
    to the running maximum ``before``."""
    t = np.maximum(tangent, 0.0)
    return np.maximum(t * t / (1.0 + t * t), before)


def _pivots(dem: np.ndarray, mask: np.ndarray, piece: SplineParams,
            lattice_origin: tuple[int, int], taps: tuple[float, ...]
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, int]:
    """A lattice's filled pivots tapered by ``taps`` (value, slopes, known, coverage) and the offsets
    (top, left) of dem[0, 0] in it, on the lattice padded by a second ring of pieces (the
    B-spline reaches two pivots out)."""
    z_l, m, top, left = pad_to_lattice(dem, mask, piece, lattice_origin)
    ring = ((piece.piece_y, piece.piece_y), (piece.piece_x, piece.piece_x))
    z_l, m = np.pad(z_l, ring), np.pad(m, ring)
    value, slope_x, slope_y, usable, coverage = tapered_fit(
        z_l, m, piece, min_valid_count(piece), min_spread_det(piece), taps)
    value, slope_x, slope_y, known = fill_missing_pivots(value, slope_x, slope_y, usable,
                                                         piece, FILL_PASSES)
    return (np.where(known, value, 0.0), np.where(known, slope_x, 0.0),
            np.where(known, slope_y, 0.0), known, coverage,
            top + piece.piece_y, left + piece.piece_x)


def _hermite_surface(rows_at: np.ndarray, cols_at: np.ndarray, piece: SplineParams,
                     v: np.ndarray, gx: np.ndarray, gy: np.ndarray, known: np.ndarray,
                     coverage: np.ndarray, top: int, left: int) -> tuple[np.ndarray, ...]:
    """Ψ, ∂Ψ/∂x, ∂Ψ/∂y (per pixel), the coverage and where Ψ is defined, at the pixels
    ``rows_at`` × ``cols_at``: the bicubic Hermite patch through the pivots."""
    j, s00, s01, s10, s11, e00, e01, e10, e11 = _hermite_with_derivatives(
        rows_at + top, piece.piece_y)
    i, t00, t01, t10, t11, u00, u01, u10, u11 = _hermite_with_derivatives(
        cols_at + left, piece.piece_x)
    col = (slice(None), None)
    a = s00[col] * v[j] + s01[col] * v[j + 1] + s10[col] * gy[j] + s11[col] * gy[j + 1]
    b = s00[col] * gx[j] + s01[col] * gx[j + 1]
    a_y = e00[col] * v[j] + e01[col] * v[j + 1] + e10[col] * gy[j] + e11[col] * gy[j + 1]
    b_y = e00[col] * gx[j] + e01[col] * gx[j + 1]
    cov_rows = s00[col] * coverage[j] + s01[col] * coverage[j + 1]
    k_rows = known[j] & known[j + 1]
    psi = t00 * a[:, i] + t01 * a[:, i + 1] + t10 * b[:, i] + t11 * b[:, i + 1]
    psi_x = u00 * a[:, i] + u01 * a[:, i + 1] + u10 * b[:, i] + u11 * b[:, i + 1]
    psi_y = t00 * a_y[:, i] + t01 * a_y[:, i + 1] + t10 * b_y[:, i] + t11 * b_y[:, i + 1]
    cov = t00 * cov_rows[:, i] + t01 * cov_rows[:, i + 1]
    return psi, psi_x, psi_y, cov, k_rows[:, i] & k_rows[:, i + 1]


def _bspline_weights(offsets: np.ndarray, n: int) -> tuple[np.ndarray, list, list]:
    """First pivot index, the cubic B-spline's four weights and their d/dx per pixel."""
    x = offsets + 0.5 - n / 2.0
    index = np.floor(x / n).astype(np.intp)
    t = (x - index * n) / n
    u = 1.0 - t
    weights = [u ** 3 / 6, (4 - 6 * t ** 2 + 3 * t ** 3) / 6,
               (1 + 3 * t + 3 * t ** 2 - 3 * t ** 3) / 6, t ** 3 / 6]
    slopes = [-u * u / 2 / n, (1.5 * t * t - 2 * t) / n, (-1.5 * t * t + t + 0.5) / n,
              t * t / 2 / n]
    return index - 1, weights, slopes


def _bspline_surface(rows_at: np.ndarray, cols_at: np.ndarray, piece: SplineParams,
                     v: np.ndarray, gx: np.ndarray, gy: np.ndarray, known: np.ndarray,
                     coverage: np.ndarray, top: int, left: int) -> tuple[np.ndarray, ...]:
    """As :func:`_hermite_surface` for the cubic B-spline of the pivots' values (a smooth
    level: C2, free of the pivots' lattice where they are a fraction of the relief's width
    apart; it reproduces planes; the pivots' slopes are not used)."""
    j, wy, dy = _bspline_weights(rows_at + top, piece.piece_y)
    i, wx, dx = _bspline_weights(cols_at + left, piece.piece_x)
    rows, cols = v.shape
    inside = ((j >= 0) & (j + 3 < rows))[:, None] & ((i >= 0) & (i + 3 < cols))[None, :]
    j, i = np.clip(j, 0, rows - 4), np.clip(i, 0, cols - 4)
    col = (slice(None), None)
    a = sum(wy[q][col] * v[j + q] for q in range(4))
    a_y = sum(dy[q][col] * v[j + q] for q in range(4))
    c_rows = sum(wy[q][col] * coverage[j + q] for q in range(4))
    k_rows = np.logical_and.reduce([known[j + q] for q in range(4)])
    psi = sum(wx[q] * a[:, i + q] for q in range(4))
    psi_x = sum(dx[q] * a[:, i + q] for q in range(4))
    psi_y = sum(wx[q] * a_y[:, i + q] for q in range(4))
    cov = sum(wx[q] * c_rows[:, i + q] for q in range(4))
    defined = np.logical_and.reduce([k_rows[:, i + q] for q in range(4)]) & inside
    return psi, psi_x, psi_y, cov, defined


def multiscale_features(dem: np.ndarray, params: MultiscaleParams,
                        valid: np.ndarray | None = None,
                        lattice_origin: tuple[int, int] = (0, 0),
                        crop: tuple[slice, slice] | None = None) -> np.ndarray:
    """The method's terms for ``dem[crop]``, in plain numpy (the reference).

    Parameters are those of :func:`multiscale_obscurance`.

    Returns
    -------
    ndarray of float64, shape (terms, rows, cols)
        F_j per near step, then per level ``c_l`` times F_l, D_l, Q_l, T_l [L_l > 0] and
        G_l [L_l <= 0] (see the module docstring); NaN where there is no data.
        ``W = exp(-Σ weights * features)``; calibration fits the weights to them.
    """
    dem = np.asarray(dem)
    if dem.ndim != 2:
        raise ValueError("dem must be a 2-D array")
    rows, cols = dem.shape
    r0, r1, c0, c1 = _crop_bounds(dem.shape, crop)
    mask = valid_mask(dem, valid)
    z = np.where(mask, dem, np.nan).astype(np.float64)
    gx_phi = _phi_gradient(dem, mask, 1)[r0:r1, c0:c1]
    gy_phi = _phi_gradient(dem, mask, 0)[r0:r1, c0:c1]
    phi = np.where(mask, dem, 0.0).astype(np.float64)[r0:r1, c0:c1]
    inner = mask[r0:r1, c0:c1]
    out = np.zeros((params.terms(), r1 - r0, c1 - c0))
    hidden = np.zeros((len(DIRECTIONS), r1 - r0, c1 - c0))
    padded = np.full((rows + 2 * r1, cols + 2 * c1), np.nan)  # any step stays inside
    padded[r1:r1 + rows, c1:c1 + cols] = z
    off_x, off_y = near_offsets(params)
    for j in range(len(params.near_x)):
        looks = [k for k in range(len(DIRECTIONS))
                 if j >= NEAR_AXES_ONLY or DIRECTIONS[k][0] == 0 or DIRECTIONS[k][1] == 0]
        for k in looks:
            oy, ox = int(off_y[j, k]), int(off_x[j, k])
            neighbour = padded[r1 + r0 + oy:r1 + r1 + oy, c1 + c0 + ox:c1 + c1 + ox]
            inv_length = 1.0 / float(np.hypot(ox * params.pixel_x, oy * params.pixel_y))
            with np.errstate(invalid="ignore"):
                tangent = (neighbour - phi - gx_phi * ox - gy_phi * oy) * inv_length
            share = _hidden_share(np.where(np.isfinite(tangent), tangent, 0.0), hidden[k])
            out[j] += (share - hidden[k]) / len(looks)
            hidden[k] = share
    ex, ey = params.direction_cosines()
    rows_at = np.arange(r0, r1, dtype=np.float64)
    cols_at = np.arange(c0, c1, dtype=np.float64)
    for level, size in enumerate(params.piece_sizes()):
        piece = params.pieces()[params.lattice_of(level)]
        surface = _bspline_surface if params.is_smooth(level) else _hermite_surface
        psi, psi_x, psi_y, cov, defined = surface(
            rows_at, cols_at, piece, *_pivots(dem, mask, piece, lattice_origin, params.taps(level)))
        defined = defined & inner
        rise = (psi - phi) / (DISTANCE * size)
        gxl = (psi_x - gx_phi) / params.pixel_x
        gyl = (psi_y - gy_phi) / params.pixel_y
        term = np.zeros_like(rise)
        for k in LEVEL_DIRECTIONS:
            share = _hidden_share(np.where(defined, rise + gxl * ex[k] + gyl * ey[k], 0.0),
                                  hidden[k])
            term += share - hidden[k]
            hidden[k] = share
        g2 = gxl * gxl + gyl * gyl
        tilt = g2 / (1.0 + g2)
        depth = np.maximum(psi - phi, 0.0) / size
        below = psi - phi > 0
        far_rise = (psi - phi) / (FAR_DISTANCE * size)
        far, none = np.zeros_like(rise), np.zeros_like(rise)  # no running maximum
        for k in LEVEL_DIRECTIONS:
            far += _hidden_share(far_rise + gxl * ex[k] + gyl * ey[k], none)
        far /= len(LEVEL_DIRECTIONS)
        terms = (term / len(LEVEL_DIRECTIONS), depth, depth * depth / (1.0 + depth * depth),
                 np.where(below, tilt, 0.0), np.where(below, 0.0, far))
        first = len(params.near_x) + len(LEVEL_TERMS) * level
        for t, value in enumerate(terms):
            out[first + t] = np.where(defined, cov * value, 0.0)
    out[:, ~inner] = np.nan
    return out


def _weights_array(params: MultiscaleParams) -> np.ndarray:
    return np.ascontiguousarray(params.weights, dtype=np.float64)


# ------------------------------------------------------------------- compiled path
def _compiled(dem: np.ndarray, valid: np.ndarray | None, params: MultiscaleParams,
              lattice_origin: tuple[int, int], bounds: tuple[int, int, int, int]) -> np.ndarray:
    from . import _multiscale_kernels as k
    from . import _tapered_kernels as t
    from .spline import kernel_mask

    dem = np.ascontiguousarray(dem)
    mask = kernel_mask(dem, valid)
    # Per level: the pieces its pivots are fitted to (a smooth level: the level before's)
    # and their taper; the moments of each size of piece are summed once.
    pieces = [params.pieces()[params.lattice_of(level)] for level in range(params.levels)]
    geometry = [_ringed_geometry(dem.shape, p, lattice_origin) for p in pieces]
    shapes = np.array([(g[2], g[3]) for g in geometry], dtype=np.int64)
    starts = np.zeros(len(pieces), dtype=np.int64)
    starts[1:] = np.cumsum(shapes[:, 0] * shapes[:, 1])[:-1]
    total = int((shapes[:, 0] * shapes[:, 1]).sum())
    value, slope_x, slope_y = np.empty(total), np.empty(total), np.empty(total)
    known = np.empty(total, dtype=np.bool_)
    coverage = np.empty(total)
    moments = np.zeros((0, 0, t.N_MOMENTS))
    summed: SplineParams | None = None
    for level, (piece, (top, left, py, px)) in enumerate(zip(pieces, geometry)):
        part = slice(starts[level], starts[level] + py * px)
        if summed is None:
            moments = t.piece_moments(dem, mask, top, left, piece.piece_y, piece.piece_x, py, px)
        elif summed != piece:
            # A piece of 2n is four pieces of n: its sums from the finer level's, never from
            # the pixels. Fine piece index of the parent's first child: (J 2n - top + f_top) / n.
            f_top, f_left = geometry[level - 1][0], geometry[level - 1][1]
            moments = t.coarser_moments(moments, (f_top - top) // summed.piece_y,
                                        (f_left - left) // summed.piece_x, summed.piece_y,
                                        summed.piece_x, py, px)
        summed = piece
        t.tapered_planes(moments, np.array(params.taps(level)), piece.piece_y, piece.piece_x,
                         min_valid_count(piece), min_spread_det(piece), value[part],
                         slope_x[part], slope_y[part], known[part], coverage[part])
        t.fill_pivots(value[part], slope_x[part], slope_y[part], known[part], py, px,
                      piece.piece_y, piece.piece_x, FILL_PASSES)
    r0, r1, c0, c1 = bounds
    return k.evaluate(dem, mask, value, slope_x, slope_y, known, coverage, starts,
                      shapes[:, 0].copy(), shapes[:, 1].copy(),
                      np.array([g[0] for g in geometry], dtype=np.int64),
                      np.array([g[1] for g in geometry], dtype=np.int64),
                      np.array([p.piece_y for p in pieces], dtype=np.int64),
                      np.array([p.piece_x for p in pieces], dtype=np.int64),
                      np.array([params.is_smooth(level) for level in range(params.levels)]),
                      np.array(params.piece_sizes()),
                      *near_offsets(params),
                      np.array([d[0] for d in DIRECTIONS], dtype=np.int64),
                      np.array([d[1] for d in DIRECTIONS], dtype=np.int64),
                      *params.direction_cosines(),
                      np.array(LEVEL_DIRECTIONS[:len(LEVEL_DIRECTIONS) // 2], dtype=np.int64),
                      NEAR_AXES_ONLY, DISTANCE, FAR_DISTANCE,
                      _weights_array(params),
                      float(params.pixel_x), float(params.pixel_y), r0, r1, c0, c1)


def _ringed_geometry(shape: tuple[int, int], piece: SplineParams,
                     lattice_origin: tuple[int, int]) -> tuple[int, int, int, int]:
    """:func:`~obscurance.methods.spline.lattice_geometry` with a second ring of pieces (the
    B-spline reaches two pivots out)."""
    top, left, py, px = lattice_geometry(shape, piece, lattice_origin)
    return top + piece.piece_y, left + piece.piece_x, py + 2, px + 2


def multiscale_obscurance(dem: np.ndarray, params: MultiscaleParams,
                          valid: np.ndarray | None = None,
                          lattice_origin: tuple[int, int] = (0, 0),
                          crop: tuple[slice, slice] | None = None,
                          engine: str = "numba") -> np.ndarray:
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
    engine : {"numba", "numpy"}
        The compiled kernels (default: one pass for the moments, one fused pass for every
        level's terms) or the numpy reference (:func:`multiscale_features`); they agree to
        rounding.

    Returns
    -------
    ndarray of float32
        W in (0, 1]; NaN where the DEM has no data.
    """
    dem = np.asarray(dem)
    if dem.ndim != 2:
        raise ValueError("dem must be a 2-D array")
    bounds = _crop_bounds(dem.shape, crop)
    r0, r1, c0, c1 = bounds
    if not valid_mask(dem, valid).any():
        return np.full((r1 - r0, c1 - c0), np.nan, dtype=np.float32)
    if engine == "numba":
        return _compiled(dem, valid, params, lattice_origin, bounds)
    if engine != "numpy":
        raise ValueError(f"unknown engine {engine!r}")
    features = multiscale_features(dem, params, valid, lattice_origin, crop)
    exponent = np.einsum("t,t...->...", _weights_array(params), features)
    return np.exp(-exponent).astype(np.float32)


# ------------------------------------------------------------------- the tiler's adapter
@dataclass(frozen=True)
class MultiscaleMethod:
    """Several spline surfaces, depth and tilt terms combined (:mod:`.multiscale`)."""

    params: MultiscaleParams
    name: str = "multiscale"
    product: str = "obscurance"
    #: dem (float32) and mask 5 B, the second level's moment sums (9 float64 per piece;
    #: the smallest pieces' are summed a row at a time), every level's pivots and coverage,
    #: the output (4 B per kept pixel), per-row buffers: 19.5 B per read pixel measured on a
    #: 1408² window with the earlier 4 px smallest pieces; the default's 32 px pieces need
    #: less, so 20 B is an upper bound (not remeasured).
    bytes_per_pixel: float = 20.0

    def halo(self) -> tuple[int, int]:
        return multiscale_halo(self.params)

    def lattice(self) -> tuple[int, int]:
        return multiscale_lattice(self.params)

    def compute(self, dem: np.ndarray, valid: np.ndarray, window: Window,
                lattice_origin: tuple[int, int],
                crop: tuple[slice, slice] | None = None) -> np.ndarray:
        return multiscale_obscurance(dem, self.params, valid=valid,
                                     lattice_origin=lattice_origin, crop=crop)

    def metadata(self) -> dict[str, str]:
        p = self.params
        return {"OBSCURANCE_METHOD": "multiscale",
                "OBSCURANCE_PIECE_PX": ",".join(f"{q.piece_x}x{q.piece_y}" for q in p.pieces()),
                "OBSCURANCE_PIXEL_Z": f"{p.pixel_x:.10g}x{p.pixel_y:.10g}",
                "OBSCURANCE_NEAR_PX": ",".join(f"{x}x{y}" for x, y in zip(p.near_x, p.near_y)),
                "OBSCURANCE_WEIGHTS": ",".join(f"{w:.6g}" for w in p.weights)}
