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
* **far field**, the paper's surfaces: Ψ_l for piece sizes ``s_l = base × 2^l`` (by default
  two levels, S and 2S) seen from P as a surface at a distance ``r_l = DISTANCE × s_l``:
  tan β_l = L_l / r_l + ∇L_l · e, with ∇L_l = ∇Ψ_l − ∇Φ in ground units and e the direction
  (Ψ_l rises above P's tangent plane by L_l + r ∇L_l · e at distance r along e).

Going outwards, a distance hides what rises above every nearer one: with B the running
maximum of sin²β over the nearer distances in direction e, distance j adds
``max(sin²β_j, B) − B``. Its average over the 8 directions is the term F_j. Each level also
keeps the terms of the previous multiscale model, which the fit still uses on DEMs with
small rasters and long slopes: its relative depth ``D_l = max(L_l, 0) / s_l``,
``Q_l = D_l² / (1 + D_l²)`` and the tilt ``T_l = |∇L_l|² / (1 + |∇L_l|²)`` counted with
one weight where P lies below Ψ_l and another where it lies above. A level's terms are
multiplied by ``c_l``, the valid fraction of the pieces around P (interpolated like Ψ's
values): beyond the raster's edge or in a void there is nothing to occlude, as the integral
has it. With fixed weights (the integral's ρ(L) = 1 − exp(−kL) counts a nearer hit as
darker, and the fit finds the weights of the shares falling with distance),

    W = exp(−Σ_j w_j F_j − Σ_l c_l (a_l D_l + b_l Q_l + p_l T_l [L_l > 0] + m_l T_l [L_l ≤ 0]))

The weights are fixed constants fitted to the horizon integral (its defaults) on real DEMs
and scored leave-one-DEM-out (see the README, "Calibration"); nothing is fitted at run time.
A plane (any tilt) hides nothing at any distance (every neighbour lies on the tangent plane,
L_l = 0 and ∇L_l = 0, so every term is 0), hence W = 1, as the integral does.

Decisions
---------
Pieces and lattice
    Every size divides the largest: one lattice (the largest piece) serves all levels, and each
    level's pieces start at global multiples of its own size, as in the spline method.
Planes
    Each piece's plane is fitted to the piece and its 8 neighbours, weighted (1, 2, 1) / 4
    per axis (:mod:`obscurance.methods.tapered_planes`): the plane of a piece alone is a box
    filter sampled on the lattice, and drew the lattice into the rings of round landforms.
    A piece of size 2n is four pieces of size n: the compiled kernel sums the least-squares
    moments once over the pixels for the smallest pieces and builds each coarser level from
    the finer one's sums. Usability thresholds (on the weighted sums) and the filling of
    missing pivots are the spline method's (:mod:`obscurance.methods.spline`).
Gradients
    ∇Ψ_l from the Hermite patch analytically; ∇Φ by central differences, one-sided next to
    nodata or the window's edge, zero where both neighbours are missing. Ground units:
    ``pixel_x``, ``pixel_y`` are a pixel's ground size in the DEM's vertical unit (for a
    geographic DEM, at its centre latitude, like the piece size).
Near field
    A neighbour that is nodata or beyond the array hides nothing (rays leaving the data are
    open, as in the integral). Steps in pixels per axis (``near_x``, ``near_y``), so a
    diagonal step goes ``near_x`` columns and ``near_y`` rows.
Locality
    A pixel depends on pieces within four of the largest pieces (its patch's pivots, two
    rounds of filling, the taper's neighbours) and on pixels within the largest near step:
    the halo is the larger of the two (both cover ∇Φ's one pixel); tiled
    output is bit-identical to untiled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from rasterio.windows import Window

from .spline import (FILL_PASSES, SplineParams, fill_missing_pivots, lattice_geometry,
                     min_spread_det, min_valid_count, pad_to_lattice, valid_mask)
from .tapered_planes import TAPS, tapered_fit

#: Default number of levels (base × 1, 2).
DEFAULT_LEVELS = 2
#: Default smallest piece, relative to the ground scale S (so the largest is 2 S).
DEFAULT_BASE_PER_SCALE = 1.0
#: Default near-field steps, relative to the ground scale S (2, 4, 8 px for S = 32 px).
DEFAULT_NEAR_PER_SCALE = (1.0 / 16.0, 1.0 / 8.0, 1.0 / 4.0)
#: Terms per level: the share it newly hides, its depth D, D's squared sine Q, the tilt
#: where P lies below Ψ and where it lies above.
LEVEL_TERMS = ("hidden", "depth", "depth_sine2", "tilt_below", "tilt_above")
#: Near steps before this one look along the axes only (none: 4 directions are not isotropic).
NEAR_AXES_ONLY = 0
#: The halo in the largest pieces: the Hermite patch's pivots one piece away, two rounds of
#: filling missing pivots from their neighbours, the tapered planes' neighbours.
PIECES_OF_HALO = 1 + FILL_PASSES + len(TAPS) // 2
#: A level's surface is seen from P at this many of its pieces.
DISTANCE = 0.4
#: The directions (row step, column step): the grid's axes and diagonals.
DIRECTIONS = ((0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1))
#: The directions (indices into :data:`DIRECTIONS`) the levels look along: all eight (a few
#: operations each). The second half is the first half's opposites (index + 4).
LEVEL_DIRECTIONS = (0, 1, 2, 3, 4, 5, 6, 7)
#: Default weights, near steps first, then the levels smallest first: fitted to the horizon
#: integral with its defaults on the real DEMs of the project's test data (README,
#: "Calibration"; ``obscurance calibrate`` refits and scores them leave-one-DEM-out).
DEFAULT_WEIGHTS: tuple[float, ...] = (
    1.112, 0.9258, 0.9986,
    0.1847, 0.001709, 0.0, 0.0, 0.0,
    0.002131, 0.0, 0.0, 0.0574, 0.05407,
)
#: Terms the default leaves out, (level, name): weights 0, not fitted by calibration. The
#: smallest level's tilt drew the piece lattice into rings (docs/method-default.md).
LEFT_OUT_TERMS = ((0, "tilt_below"), (0, "tilt_above"))


def left_out_terms(params: MultiscaleParams) -> list[int]:
    """Indices into the weights of :data:`LEFT_OUT_TERMS` (those of levels that exist)."""
    return [len(params.near_x) + len(LEVEL_TERMS) * level + LEVEL_TERMS.index(name)
            for level, name in LEFT_OUT_TERMS if level < params.levels]


def near_offsets(params: MultiscaleParams) -> tuple[np.ndarray, np.ndarray]:
    """Pixel offsets (columns, rows), shape (near steps, directions), of the near field's
    neighbours: along the axes at the step, along the diagonals at the step over √2 (rounded,
    at least 1 px), so that every direction looks about as far on the ground."""
    off_x = np.zeros((len(params.near_x), len(DIRECTIONS)), dtype=np.int64)
    off_y = np.zeros_like(off_x)
    for j, (step_x, step_y) in enumerate(zip(params.near_x, params.near_y)):
        for k, (d_row, d_col) in enumerate(DIRECTIONS):
            diagonal = d_row != 0 and d_col != 0
            off_x[j, k] = d_col * (max(1, round(step_x / math.sqrt(2.0))) if diagonal else step_x)
            off_y[j, k] = d_row * (max(1, round(step_y / math.sqrt(2.0))) if diagonal else step_y)
    return off_x, off_y


def near_steps(scale_x: float, scale_y: float) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The default near-field steps in pixels per axis for a ground scale of
    ``scale_x`` × ``scale_y`` pixels (at least one pixel each)."""
    return (tuple(max(1, round(scale_x * f)) for f in DEFAULT_NEAR_PER_SCALE),
            tuple(max(1, round(scale_y * f)) for f in DEFAULT_NEAR_PER_SCALE))


@dataclass(frozen=True)
class MultiscaleParams:
    """Parameters of the multiscale method, in pixels and DEM vertical units.

    Attributes
    ----------
    base_x, base_y : int
        The smallest piece in pixels (>= 2); level l's piece is ``base * 2**l``.
    levels : int
        Number of piece sizes (>= 1).
    pixel_x, pixel_y : float
        Ground size of a pixel in the DEM's vertical unit (for slopes and relative depths).
    near_x, near_y : tuple of int
        The near-field steps in pixels along each axis (>= 1, as many in each).
    weights : tuple of float
        One weight per near step, then per level (smallest first) one per
        :data:`LEVEL_TERMS` (>= 0).
    """

    base_x: int
    base_y: int
    levels: int
    pixel_x: float
    pixel_y: float
    near_x: tuple[int, ...] = (2, 4, 8)
    near_y: tuple[int, ...] = (2, 4, 8)
    weights: tuple[float, ...] = DEFAULT_WEIGHTS

    def __post_init__(self) -> None:
        if self.base_x < 2 or self.base_y < 2:
            raise ValueError("pieces must be at least 2 pixels on each side")
        if self.levels < 1:
            raise ValueError("at least one piece size")
        for name in ("pixel_x", "pixel_y"):
            value = getattr(self, name)
            if not (value > 0 and np.isfinite(value)):
                raise ValueError(f"{name} must be positive")
        if len(self.near_x) != len(self.near_y) or not all(
                int(v) == v and v >= 1 for v in self.near_x + self.near_y):
            raise ValueError("near steps must be whole pixels >= 1, as many along each axis")
        weights = np.asarray(self.weights, dtype=np.float64)
        if weights.shape != (self.terms(),):
            raise ValueError(f"weights must be {self.terms()} numbers (one per near step, "
                             f"then {len(LEVEL_TERMS)} per level)")
        if not (np.all(np.isfinite(weights)) and np.all(weights >= 0)):
            raise ValueError("weights must be finite numbers >= 0")

    def terms(self) -> int:
        """Number of terms (and weights): the near steps, then the levels' terms."""
        return len(self.near_x) + len(LEVEL_TERMS) * self.levels

    def pieces(self) -> list[SplineParams]:
        """The spline sub-methods (C = 0, k unused), smallest first."""
        return [SplineParams(self.base_x << i, self.base_y << i, 0.0, 0.0)
                for i in range(self.levels)]

    def piece_sizes(self) -> list[float]:
        """Ground edge of each piece (geometric mean of its sides) in the DEM's vertical unit."""
        return [float(np.sqrt(p.piece_x * self.pixel_x * p.piece_y * self.pixel_y))
                for p in self.pieces()]

    def direction_cosines(self) -> tuple[np.ndarray, np.ndarray]:
        """Ground unit vectors (x along columns, y along rows) of :data:`DIRECTIONS`."""
        ex = np.array([dc * self.pixel_x for _, dc in DIRECTIONS])
        ey = np.array([dr * self.pixel_y for dr, _ in DIRECTIONS])
        length = np.hypot(ex, ey)
        return ex / length, ey / length


def multiscale_halo(params: MultiscaleParams) -> tuple[int, int]:
    """Context (x, y) in pixels: four of the largest pieces (a pixel's Hermite patch, two
    rounds of filling pivots, and the taper's one piece beside each), or the largest near
    step if that is further (either covers ∇Φ's one pixel too)."""
    largest = params.pieces()[-1]
    return (max(PIECES_OF_HALO * largest.piece_x, max(params.near_x) + 1),
            max(PIECES_OF_HALO * largest.piece_y, max(params.near_y) + 1))


def multiscale_lattice(params: MultiscaleParams) -> tuple[int, int]:
    """The period (x, y) of read windows: the largest piece (a multiple of every piece)."""
    largest = params.pieces()[-1]
    return largest.piece_x, largest.piece_y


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
        T_l [L_l <= 0] (see the module docstring); NaN where there is no data.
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
    for level, (piece, size) in enumerate(zip(params.pieces(), params.piece_sizes())):
        z_l, m, top, left = pad_to_lattice(dem, mask, piece, lattice_origin)
        value, slope_x, slope_y, usable, coverage = tapered_fit(
            z_l, m, piece, min_valid_count(piece), min_spread_det(piece))
        value, slope_x, slope_y, known = fill_missing_pivots(value, slope_x, slope_y, usable,
                                                             piece, FILL_PASSES)
        j, s00, s01, s10, s11, e00, e01, e10, e11 = _hermite_with_derivatives(  # type: ignore[assignment]
            np.arange(r0, r1, dtype=np.float64) + top, piece.piece_y)
        i, t00, t01, t10, t11, u00, u01, u10, u11 = _hermite_with_derivatives(
            np.arange(c0, c1, dtype=np.float64) + left, piece.piece_x)
        v = np.where(known, value, 0.0)
        gx = np.where(known, slope_x, 0.0)
        gy = np.where(known, slope_y, 0.0)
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
        defined = k_rows[:, i] & k_rows[:, i + 1] & inner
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
        terms = (term / len(LEVEL_DIRECTIONS), depth, depth * depth / (1.0 + depth * depth),
                 np.where(below, tilt, 0.0), np.where(below, 0.0, tilt))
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
    pieces = params.pieces()
    geometry = [lattice_geometry(dem.shape, p, lattice_origin) for p in pieces]
    shapes = np.array([(g[2], g[3]) for g in geometry], dtype=np.int64)
    offsets = np.zeros(len(pieces), dtype=np.int64)
    offsets[1:] = np.cumsum(shapes[:, 0] * shapes[:, 1])[:-1]
    total = int((shapes[:, 0] * shapes[:, 1]).sum())
    value, slope_x, slope_y = np.empty(total), np.empty(total), np.empty(total)
    known = np.empty(total, dtype=np.bool_)
    coverage = np.empty(total)
    taps = np.array(TAPS)
    moments = np.zeros((0, 0, t.N_MOMENTS))
    for level, (piece, (top, left, py, px)) in enumerate(zip(pieces, geometry)):
        part = slice(offsets[level], offsets[level] + py * px)
        if level == 0:
            moments = t.piece_moments(dem, mask, top, left, piece.piece_y, piece.piece_x, py, px)
        else:
            # A piece of 2n is four pieces of n: its sums from the finer level's, never from
            # the pixels. Fine piece index of the parent's first child: (J 2n - top + f_top) / n.
            fine = pieces[level - 1]
            f_top, f_left = geometry[level - 1][0], geometry[level - 1][1]
            moments = t.coarser_moments(moments, (f_top - top) // fine.piece_y,
                                        (f_left - left) // fine.piece_x, fine.piece_y,
                                        fine.piece_x, py, px)
        t.tapered_planes(moments, taps, piece.piece_y, piece.piece_x, min_valid_count(piece),
                         min_spread_det(piece), value[part], slope_x[part], slope_y[part],
                         known[part], coverage[part])
        t.fill_pivots(value[part], slope_x[part], slope_y[part], known[part], py, px,
                      piece.piece_y, piece.piece_x, FILL_PASSES)
    r0, r1, c0, c1 = bounds
    return k.evaluate(dem, mask, value, slope_x, slope_y, known, coverage, offsets,
                      shapes[:, 0].copy(), shapes[:, 1].copy(),
                      np.array([g[0] for g in geometry], dtype=np.int64),
                      np.array([g[1] for g in geometry], dtype=np.int64),
                      np.array([p.piece_y for p in pieces], dtype=np.int64),
                      np.array([p.piece_x for p in pieces], dtype=np.int64),
                      np.array(params.piece_sizes()),
                      *near_offsets(params),
                      np.array([d[0] for d in DIRECTIONS], dtype=np.int64),
                      np.array([d[1] for d in DIRECTIONS], dtype=np.int64),
                      *params.direction_cosines(),
                      np.array(LEVEL_DIRECTIONS[:len(LEVEL_DIRECTIONS) // 2], dtype=np.int64),
                      NEAR_AXES_ONLY, DISTANCE,
                      _weights_array(params),
                      float(params.pixel_x), float(params.pixel_y), r0, r1, c0, c1)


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
