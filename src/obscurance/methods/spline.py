"""The paper's O(N) obscurance heuristic for heightfields: the **spline** method.

A. V. Smal, "Illumination model for landscapes", part "Landscape illumination":

1. Cut the DEM Φ into square pieces and fit a least-squares plane Λ to each piece.
2. At each piece's centre take the plane's value and its slopes ∂Λ/∂x, ∂Λ/∂y as pivots.
3. Ψ is the bicubic (Hermite) spline surface through the pivots' values and slopes.
4. W = 1 − ρ̄(Ψ − Φ), where ρ̄(L) = 0 for L < C and ρ̄(L) = 1 − exp(−k (L − C)) otherwise,
   i.e. ``W = exp(-k * max(Ψ - Φ - C, 0))``.

Everything is computed in *pixel* space: plane slopes are in z units per pixel and the
Hermite tangents are scaled by the piece size in pixels, so the horizontal unit only enters
through the piece size in pixels (which the caller derives from a ground length). C is in the
DEM's vertical unit and k per vertical unit.

What the paper leaves open, and what we decided
-----------------------------------------------
Lattice
    Pieces are ``piece_x`` × ``piece_y`` pixels on a lattice anchored to a *global* pixel
    index (``lattice_origin`` is the global row/column of ``dem[0, 0]``; the pipeline derives it
    from the CRS coordinates, so separate windows, files and tiles on one grid share pieces).
Partial pieces and voids
    A piece's plane is fitted to the valid pixels it has (least squares, with the pivot at the
    piece's nominal centre). A piece is *usable* when at least a quarter of its pixels (and at
    least 3) are valid and their positions span both axes (the determinant of their centred
    coordinate covariance is at least 1/16 of a full piece's); otherwise its pivot is missing.
Missing pivots and the border
    A missing pivot is filled from its usable 8-neighbours: the mean of their planes
    extrapolated to its centre, and the mean of their slopes. This runs twice (reaching two
    pieces away). Pixels beyond the outermost pivot centres (the half-piece band along the
    raster edge, or along a void) therefore interpolate towards pivots that continue the edge
    pieces' planes: no free cubic extrapolation. A valid pixel whose four pivots cannot all be
    filled (an isolated speck of data) gets Ψ = Φ, i.e. L = 0.
Twist term
    The cross derivative ∂²Ψ/∂x∂y at the pivots is zero: the planes Λ have none. With it the
    tensor-product Hermite patches join with continuous value and gradient (C¹).
Locality
    Each pixel depends only on pieces within three pieces of its own, so a window read with a
    halo of three pieces, snapped outward to the lattice (:func:`spline_halo`,
    :func:`spline_lattice`), gives bit-identical results to the whole raster.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from rasterio.windows import Window

#: Fraction of a piece's pixels that must be valid for its plane to be used.
MIN_VALID_FRACTION = 0.25
#: A piece's valid pixels must spread at least this fraction of a full piece (covariance det).
MIN_SPREAD_FRACTION = 1.0 / 16.0
#: How many rounds of filling missing pivots from their neighbours.
FILL_PASSES = 2


@dataclass(frozen=True)
class SplineParams:
    """Parameters of the spline method, resolved into pixels and DEM vertical units.

    Attributes
    ----------
    piece_x, piece_y : int
        Piece width and height in pixels (>= 2).
    offset : float
        The paper's C, in the DEM's vertical unit.
    decay : float
        The paper's k, per DEM vertical unit (>= 0).
    """

    piece_x: int
    piece_y: int
    offset: float
    decay: float

    def __post_init__(self) -> None:
        if self.piece_x < 2 or self.piece_y < 2:
            raise ValueError("pieces must be at least 2 pixels on each side")
        if not (self.decay >= 0 and np.isfinite(self.decay)):
            raise ValueError("decay must be a finite number >= 0")
        if not np.isfinite(self.offset):
            raise ValueError("offset must be finite")


def spline_halo(params: SplineParams) -> tuple[int, int]:
    """Context (x, y) in pixels a window needs on each side: three pieces."""
    return 3 * params.piece_x, 3 * params.piece_y


def spline_lattice(params: SplineParams) -> tuple[int, int]:
    """The period (x, y) to which read windows must be aligned: one piece."""
    return params.piece_x, params.piece_y


def valid_mask(dem: np.ndarray, valid: np.ndarray | None) -> np.ndarray:
    mask = np.isfinite(dem)
    if valid is not None:
        if valid.shape != dem.shape:
            raise ValueError("valid mask and dem differ in shape")
        mask &= valid.astype(bool, copy=False)
    return mask


def kernel_mask(dem: np.ndarray, valid: np.ndarray | None) -> np.ndarray:
    """The mask the compiled kernels take: ``valid`` as is (they skip non-finite heights
    themselves), or where ``dem`` is finite."""
    if valid is None:
        return np.isfinite(dem)
    if valid.shape != dem.shape:
        raise ValueError("valid mask and dem differ in shape")
    return np.ascontiguousarray(valid, dtype=bool)


def lattice_geometry(shape: tuple[int, int], params: SplineParams,
                      lattice_origin: tuple[int, int]) -> tuple[int, int, int, int]:
    """Padding (top, left) that puts dem[0, 0] on the lattice, with one ring of pieces around,
    and the padded lattice's size in pieces (py, px)."""
    ny, nx = params.piece_y, params.piece_x
    rows, cols = shape
    top = int(lattice_origin[0]) % ny + ny
    left = int(lattice_origin[1]) % nx + nx
    bottom = (-(top + rows)) % ny + ny
    right = (-(left + cols)) % nx + nx
    return top, left, (top + rows + bottom) // ny, (left + cols + right) // nx


def pad_to_lattice(dem: np.ndarray, mask: np.ndarray, params: SplineParams,
                    lattice_origin: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Pad with nodata to whole pieces plus one ring of pieces; return offsets of dem[0, 0]."""
    rows, cols = dem.shape
    top, left, py, px = lattice_geometry(dem.shape, params, lattice_origin)
    z = np.zeros((py * params.piece_y, px * params.piece_x), dtype=np.float64)
    m = np.zeros(z.shape, dtype=bool)
    inner = (slice(top, top + rows), slice(left, left + cols))
    z[inner] = np.where(mask, dem, 0.0)
    m[inner] = mask
    return z, m, top, left


def fit_planes(z: np.ndarray, m: np.ndarray, params: SplineParams
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares plane of each whole piece of a lattice-aligned array.

    Parameters
    ----------
    z : ndarray of float64, shape (Py*piece_y, Px*piece_x)
        Heights, zero where invalid.
    m : ndarray of bool, same shape
        Valid pixels.
    params : SplineParams

    Returns
    -------
    value, slope_x, slope_y : ndarray of float64, shape (Py, Px)
        The plane at the piece centre and its slopes (z per pixel, x = columns, y = rows).
    usable : ndarray of bool, shape (Py, Px)
        Whether the piece had enough, well-spread valid pixels.
    """
    ny, nx = params.piece_y, params.piece_x
    py, px = z.shape[0] // ny, z.shape[1] // nx
    du = np.arange(nx, dtype=np.float64) + 0.5 - nx / 2.0
    dv = np.arange(ny, dtype=np.float64) + 0.5 - ny / 2.0
    z4 = z.reshape(py, ny, px, nx)
    m4 = m.reshape(py, ny, px, nx).astype(np.float64)

    def along_rows(a: np.ndarray) -> np.ndarray:
        # Sum over the piece's rows; make that axis last and contiguous so the order of
        # summation is the same for every piece whatever the array's size.
        return np.ascontiguousarray(a.transpose(0, 2, 1))

    # Sums over each row of each piece (last, contiguous axis: a fixed summation order).
    m0 = along_rows(m4.sum(axis=-1))
    mx = along_rows((m4 * du).sum(axis=-1))
    mxx = along_rows((m4 * (du * du)).sum(axis=-1))
    z0 = along_rows(z4.sum(axis=-1))
    zx = along_rows((z4 * du).sum(axis=-1))
    del m4
    s1 = m0.sum(axis=-1)
    sx = mx.sum(axis=-1)
    sy = (m0 * dv).sum(axis=-1)
    sxx = mxx.sum(axis=-1)
    syy = (m0 * (dv * dv)).sum(axis=-1)
    sxy = (mx * dv).sum(axis=-1)
    sz = z0.sum(axis=-1)
    sxz = zx.sum(axis=-1)
    syz = (z0 * dv).sum(axis=-1)

    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.where(s1 > 0, s1, 1.0)
        mu_x, mu_y, z_mean = sx / n, sy / n, sz / n
        cxx = sxx / n - mu_x * mu_x
        cyy = syy / n - mu_y * mu_y
        cxy = sxy / n - mu_x * mu_y
        czx = sxz / n - mu_x * z_mean
        czy = syz / n - mu_y * z_mean
        det = cxx * cyy - cxy * cxy
        usable = (s1 >= min_valid_count(params)) & (det >= min_spread_det(params))
        safe_det = np.where(usable, det, 1.0)
        slope_x = np.where(usable, (czx * cyy - czy * cxy) / safe_det, 0.0)
        slope_y = np.where(usable, (cxx * czy - cxy * czx) / safe_det, 0.0)
        value = np.where(usable, z_mean - slope_x * mu_x - slope_y * mu_y, 0.0)
    return value, slope_x, slope_y, usable


def fill_missing_pivots(value: np.ndarray, slope_x: np.ndarray, slope_y: np.ndarray,
                        usable: np.ndarray, params: SplineParams, passes: int = FILL_PASSES
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Fill missing pivots from their usable 8-neighbours' planes, ``passes`` times.

    Returns new arrays (the inputs are not modified): value, slope_x, slope_y, known.
    """
    value, slope_x, slope_y, known = value.copy(), slope_x.copy(), slope_y.copy(), usable.copy()
    py, px = value.shape
    for _ in range(passes):
        if known.all() or not known.any():
            break
        pad = lambda a: np.pad(a, 1)  # noqa: E731 - zero padding, known=False outside
        v, gx, gy, k = pad(value), pad(slope_x), pad(slope_y), pad(known)
        acc_v = np.zeros((py, px))
        acc_gx = np.zeros((py, px))
        acc_gy = np.zeros((py, px))
        count = np.zeros((py, px))
        for dj in (-1, 0, 1):
            for di in (-1, 0, 1):
                if dj == 0 and di == 0:
                    continue
                sl = (slice(1 + dj, 1 + dj + py), slice(1 + di, 1 + di + px))
                w = k[sl]
                # The neighbour's plane extrapolated to this pivot (offset -di, -dj pieces).
                extrap = v[sl] - gx[sl] * (di * params.piece_x) - gy[sl] * (dj * params.piece_y)
                acc_v += np.where(w, extrap, 0.0)
                acc_gx += np.where(w, gx[sl], 0.0)
                acc_gy += np.where(w, gy[sl], 0.0)
                count += w
        fill = ~known & (count > 0)
        c = np.where(fill, count, 1.0)
        value = np.where(fill, acc_v / c, value)
        slope_x = np.where(fill, acc_gx / c, slope_x)
        slope_y = np.where(fill, acc_gy / c, slope_y)
        known = known | fill
    return value, slope_x, slope_y, known


def _hermite_weights(offsets: np.ndarray, n: int) -> tuple[np.ndarray, ...]:
    """Interval index and Hermite basis (h00, h01, n*h10, n*h11) for pixel centre offsets.

    ``offsets`` are pixel-centre coordinates relative to the start of the padded array; pivot
    ``i`` sits at ``i*n + n/2``.
    """
    x = offsets + 0.5 - n / 2.0
    index = np.floor(x / n).astype(np.intp)
    t = (x - index * n) / n
    t2, t3 = t * t, t * t * t
    h00 = 2 * t3 - 3 * t2 + 1
    h01 = -2 * t3 + 3 * t2
    h10 = (t3 - 2 * t2 + t) * n
    h11 = (t3 - t2) * n
    return index, h00, h01, h10, h11


def hermite_surface(value: np.ndarray, slope_x: np.ndarray, slope_y: np.ndarray,
                    known: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                    params: SplineParams) -> tuple[np.ndarray, np.ndarray]:
    """Evaluate Ψ at pixel centres (rows × cols of the padded lattice array).

    Returns
    -------
    psi : ndarray of float64, shape (len(rows), len(cols))
    defined : ndarray of bool, same shape
        False where one of the four surrounding pivots is unknown.
    """
    j, s00, s01, s10, s11 = _hermite_weights(rows.astype(np.float64), params.piece_y)
    i, t00, t01, t10, t11 = _hermite_weights(cols.astype(np.float64), params.piece_x)
    v = np.where(known, value, 0.0)
    gx = np.where(known, slope_x, 0.0)
    gy = np.where(known, slope_y, 0.0)
    col = (slice(None), None)
    # Along y for every pivot column: Ψ(x_i, y) and ∂Ψ/∂x(x_i, y) (twist = 0).
    a = (s00[col] * v[j] + s01[col] * v[j + 1] + s10[col] * gy[j] + s11[col] * gy[j + 1])
    b = s00[col] * gx[j] + s01[col] * gx[j + 1]
    k_rows = known[j] & known[j + 1]
    # Along x between pivot columns.
    psi = t00 * a[:, i] + t01 * a[:, i + 1] + t10 * b[:, i] + t11 * b[:, i + 1]
    defined = k_rows[:, i] & k_rows[:, i + 1]
    return psi, defined


def obscurance_from_depth(depth: np.ndarray, offset: float, decay: float) -> np.ndarray:
    """The paper's W = 1 − ρ̄(L) for depths L = Ψ − Φ: ``exp(-k * max(L - C, 0))``."""
    return np.exp(-decay * np.maximum(depth - offset, 0.0))


@dataclass(frozen=True)
class Pivots:
    """The pivot lattice of one array: planes at piece centres, missing ones filled.

    Pivot ``(j, i)`` sits at array pixel coordinate ``(top + (j + 0.5) * piece_y,
    left + (i + 0.5) * piece_x)`` (pixel-edge coordinates; pixel ``r`` spans ``[r, r+1)``).
    """

    value: np.ndarray
    slope_x: np.ndarray
    slope_y: np.ndarray
    known: np.ndarray
    top: int
    left: int


def min_valid_count(params: SplineParams) -> float:
    return max(3.0, float(np.ceil(MIN_VALID_FRACTION * params.piece_x * params.piece_y)))


def min_spread_det(params: SplineParams) -> float:
    nx, ny = params.piece_x, params.piece_y
    return MIN_SPREAD_FRACTION * ((nx * nx - 1) / 12.0) * ((ny * ny - 1) / 12.0)


def spline_pivots(dem: np.ndarray, valid: np.ndarray | None, params: SplineParams,
                  lattice_origin: tuple[int, int] = (0, 0), engine: str = "numba") -> Pivots:
    """Steps 1–2 of the method: least-squares planes of the pieces, missing pivots filled.

    Parameters
    ----------
    dem : ndarray, shape (rows, cols)
        Heights; NaN counts as nodata. Not modified.
    valid : ndarray of bool or None
        False where the DEM has no data.
    params : SplineParams
    lattice_origin : (int, int)
        Global (row, column) of ``dem[0, 0]`` on the piece lattice.
    engine : {"numba", "numpy"}
        The compiled kernel, or the plain numpy reference (same results to rounding).

    Returns
    -------
    Pivots
    """
    if engine == "numba":
        from ._spline_kernels import fit_pieces

        top, left, py, px = lattice_geometry(dem.shape, params, lattice_origin)
        value, slope_x, slope_y, usable = fit_pieces(
            np.ascontiguousarray(dem), kernel_mask(dem, valid), top, left, params.piece_y,
            params.piece_x, py, px, min_valid_count(params), min_spread_det(params))
    elif engine == "numpy":
        mask = valid_mask(dem, valid)
        z, m, top, left = pad_to_lattice(dem, mask, params, lattice_origin)
        value, slope_x, slope_y, usable = fit_planes(z, m, params)
    else:
        raise ValueError(f"unknown engine {engine!r}")
    value, slope_x, slope_y, known = fill_missing_pivots(value, slope_x, slope_y, usable, params)
    return Pivots(value, slope_x, slope_y, known, -top, -left)


def evaluate_obscurance(dem: np.ndarray, valid: np.ndarray | None, pivots: Pivots,
                        params: SplineParams, crop: tuple[slice, slice] | None = None,
                        engine: str = "numba") -> np.ndarray:
    """Steps 3–4: Ψ by bicubic Hermite interpolation of the pivots, then W = 1 − ρ̄(Ψ − Φ).

    Parameters
    ----------
    dem, valid : ndarray
        As given to :func:`spline_pivots`.
    pivots : Pivots
    params : SplineParams
    crop : (slice, slice), optional
        Evaluate only ``dem[crop]`` (steps of 1); default the whole array.
    engine : {"numba", "numpy"}

    Returns
    -------
    ndarray of float32
        W for ``dem[crop]``; NaN where there is no data.
    """
    rows, cols = dem.shape
    crop = crop or (slice(0, rows), slice(0, cols))
    r0, r1, _ = crop[0].indices(rows)
    c0, c1, _ = crop[1].indices(cols)
    if engine == "numba":
        from ._spline_kernels import evaluate

        return evaluate(np.ascontiguousarray(dem), kernel_mask(dem, valid), pivots.value,
                        pivots.slope_x, pivots.slope_y, pivots.known, -pivots.top,
                        -pivots.left, params.piece_y, params.piece_x, r0, r1, c0, c1,
                        float(params.offset), float(params.decay))
    if engine != "numpy":
        raise ValueError(f"unknown engine {engine!r}")
    depth = spline_depth(dem, valid, pivots, params, crop)
    mask = np.isfinite(depth)
    w = obscurance_from_depth(np.where(mask, depth, 0.0), params.offset, params.decay)
    return np.where(mask, w, np.nan).astype(np.float32)


def spline_depth(dem: np.ndarray, valid: np.ndarray | None, pivots: Pivots,
                 params: SplineParams, crop: tuple[slice, slice] | None = None) -> np.ndarray:
    """The depth L = Ψ − Φ below the spline surface (DEM vertical units) for ``dem[crop]``.

    Float64; NaN where there is no data; 0 where Ψ is undefined (an isolated speck of data).
    The numpy reference of steps 3–4 and what calibration fits C and k to.
    """
    rows, cols = dem.shape
    crop = crop or (slice(0, rows), slice(0, cols))
    r0, r1, _ = crop[0].indices(rows)
    c0, c1, _ = crop[1].indices(cols)
    phi = np.asarray(dem[r0:r1, c0:c1], dtype=np.float64)
    mask = valid_mask(dem[r0:r1, c0:c1], None if valid is None else valid[r0:r1, c0:c1])
    psi, defined = hermite_surface(pivots.value, pivots.slope_x, pivots.slope_y, pivots.known,
                                   np.arange(r0, r1) - pivots.top,
                                   np.arange(c0, c1) - pivots.left, params)
    depth = np.where(defined & mask, psi - np.where(mask, phi, 0.0), 0.0)
    return np.where(mask, depth, np.nan)


def spline_obscurance(dem: np.ndarray, params: SplineParams, valid: np.ndarray | None = None,
                      lattice_origin: tuple[int, int] = (0, 0),
                      crop: tuple[slice, slice] | None = None,
                      engine: str = "numba") -> np.ndarray:
    """Obscurance W of a DEM array by the paper's spline heuristic.

    Parameters
    ----------
    dem : ndarray, shape (rows, cols)
        Heights in one vertical unit. NaN counts as nodata. Not modified.
    params : SplineParams
        Piece size in pixels, C and k in the DEM's vertical unit.
    valid : ndarray of bool, optional
        False where the DEM has no data (in addition to NaN).
    lattice_origin : (int, int)
        Global (row, column) of ``dem[0, 0]`` on the piece lattice; pieces start at global
        indices that are multiples of the piece size. ``(0, 0)`` starts them at ``dem[0, 0]``.
    crop : (slice, slice), optional
        Return W only for ``dem[crop]`` (the pieces are still fitted on the whole array).
    engine : {"numba", "numpy"}
        The compiled kernels (default) or the plain numpy reference; they agree to rounding
        (|ΔW| < 1e-5).

    Returns
    -------
    ndarray of float32
        W in [0, 1]; NaN where the DEM has no data. Everything outside the array is treated
        as nodata.
    """
    dem = np.asarray(dem)
    if dem.ndim != 2:
        raise ValueError("dem must be a 2-D array")
    if not valid_mask(dem, valid).any():
        rows, cols = dem.shape
        crop = crop or (slice(0, rows), slice(0, cols))
        return np.full(dem[crop].shape, np.nan, dtype=np.float32)
    pivots = spline_pivots(dem, valid, params, lattice_origin, engine)
    return evaluate_obscurance(dem, valid, pivots, params, crop, engine)


# ------------------------------------------------------------------- the tiler's adapter
@dataclass(frozen=True)
class SplineMethod:
    """The paper's spline heuristic, for the tiler."""

    params: SplineParams
    name: str = "spline"
    product: str = "obscurance"
    bytes_per_pixel: float = 24.0

    def halo(self) -> tuple[int, int]:
        return spline_halo(self.params)

    def lattice(self) -> tuple[int, int]:
        return spline_lattice(self.params)

    def compute(self, dem: np.ndarray, valid: np.ndarray, window: Window,
                lattice_origin: tuple[int, int],
                crop: tuple[slice, slice] | None = None) -> np.ndarray:
        return spline_obscurance(dem, self.params, valid=valid, lattice_origin=lattice_origin,
                                 crop=crop)

    def metadata(self) -> dict[str, str]:
        p = self.params
        return {"OBSCURANCE_METHOD": "spline",
                "OBSCURANCE_PIECE_PX": f"{p.piece_x}x{p.piece_y}",
                "OBSCURANCE_OFFSET_Z": f"{p.offset:.10g}",
                "OBSCURANCE_DECAY_PER_Z": f"{p.decay:.10g}"}
