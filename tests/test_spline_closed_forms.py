"""The spline method against closed forms and an independent reference (lstsq + scipy).

Geometry (the convention every test here states for itself, not read from the code): pixel
``r`` spans ``[r, r + 1)``, so its centre is at ``r + 0.5``; piece ``J`` of size ``n`` covers
global pixels ``[J n, (J + 1) n)`` and its pivot sits at its centre ``J n + n / 2``. The
pixel centres of a piece are then at offsets ``u = -(n-1)/2, ..., (n-1)/2`` from the pivot.

Closed form on a paraboloid ``z = a (x - x0)^2 + b (y - y0)^2`` (x along columns, pixel
units): over a piece centred on ``(xc, yc)`` the least-squares plane has the slopes of the
tangent plane at the centre (odd moments of ``u`` vanish) and, at the centre, the value
``z(xc, yc) + a mean(u^2) + b mean(v^2)`` with ``mean(u^2) = (n_x^2 - 1) / 12``. So every
pivot lies ``delta = a (n_x^2 - 1)/12 + b (n_y^2 - 1)/12`` above the surface with the
surface's exact gradient. A cubic Hermite reproduces a quadratic from exact values and
slopes, the tensor product with zero twist reproduces ``a x^2 + b y^2`` (no ``xy`` term),
and a constant offset of the values stays a constant: Psi = z + delta exactly wherever the
four surrounding pivots come from whole pieces. Hence ``W = exp(-k max(delta - C, 0))``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import CubicHermiteSpline

from obscurance.methods.spline import (SplineParams, spline_depth, spline_obscurance,
                                       spline_pivots)

from conftest import fractal_terrain

ENGINES = ["numba", "numpy"]


def whole_piece_pivots(start: int, length: int, n: int) -> np.ndarray:
    """Pivot coordinates (array pixel-edge coordinates) of the pieces lying wholly inside an
    axis of ``length`` pixels whose pixel 0 has global index ``start``."""
    first = -(-start // n)                  # ceil(start / n)
    last = (start + length) // n - 1
    return np.array([j * n + n / 2.0 - start for j in range(first, last + 1)])


def interior(start: int, length: int, n: int) -> np.ndarray:
    """Pixels whose centre lies between the first and last whole-piece pivot (inclusive)."""
    pivots = whole_piece_pivots(start, length, n)
    centres = np.arange(length) + 0.5
    if len(pivots) < 2:
        return np.zeros(length, bool)
    return (centres >= pivots[0]) & (centres <= pivots[-1])


def paraboloid(rows: int, cols: int, a: float, b: float) -> np.ndarray:
    y, x = np.mgrid[0:rows, 0:cols].astype(np.float64) + 0.5
    return a * (x - 0.4 * cols) ** 2 + b * (y - 0.6 * rows) ** 2 + 100.0


# ------------------------------------------------------------------- paraboloid

PARABOLOIDS = [  # rows, cols, (piece_x, piece_y), origin (row, col), a, b
    (97, 131, (8, 8), (0, 0), 0.01, 0.02),
    (97, 131, (7, 11), (5, 13), 0.01, 0.02),     # rectangular, odd: pivots on pixel centres
    (90, 120, (16, 5), (-7, 3), 0.05, -0.01),    # a saddle
    (4, 4, (2, 2), (0, 0), 0.3, 0.1),            # tiny: the 2 x 2 interior of a 4 x 4 raster
    (61, 45, (6, 9), (2, -4), -0.004, 0.03),
]


@pytest.mark.parametrize("rows, cols, piece, origin, a, b", PARABOLOIDS)
@pytest.mark.parametrize("engine", ENGINES)
def test_paraboloid_interior_is_exactly_delta_below(rows, cols, piece, origin, a, b, engine):
    """W = exp(-k (delta - C)) exactly in the interior.

    Catches: bilinear (or any non-Hermite) interpolation of the pivots, tangents not scaled
    by the piece size, pivots or pixel centres shifted by half a pixel, the plane's value
    taken at the wrong point of the piece, x/y piece sizes swapped, k or C misapplied.
    """
    nx, ny = piece
    delta = a * (nx * nx - 1) / 12.0 + b * (ny * ny - 1) / 12.0
    offset, decay = -0.5, 0.7
    assert delta - offset > 0.2
    dem = paraboloid(rows, cols, a, b)
    params = SplineParams(nx, ny, offset, decay)
    inside = np.ix_(interior(origin[0], rows, ny), interior(origin[1], cols, nx))
    assert dem[inside].size >= 4
    w = spline_obscurance(dem, params, lattice_origin=origin, engine=engine)
    np.testing.assert_allclose(w[inside], math.exp(-decay * (delta - offset)), rtol=2e-7)
    if engine == "numpy":  # the float64 depth itself
        pivots = spline_pivots(dem, None, params, origin, engine="numpy")
        depth = spline_depth(dem, None, pivots, params)
        np.testing.assert_allclose(depth[inside], delta, rtol=0, atol=1e-9)


@pytest.mark.parametrize("engine", ENGINES)
def test_paraboloid_depth_below_offset_gives_exactly_one(engine):
    """rho~(L) = 0 for L < C: W is exactly 1 where delta < C.

    Catches: the max(L - C, 0) clamp lost (W > 1), the comparison the wrong way round.
    """
    a, b, n = 0.01, 0.02, 8
    delta = (a + b) * (n * n - 1) / 12.0        # 0.1575
    dem = paraboloid(80, 96, a, b)
    inside = np.ix_(interior(0, 80, n), interior(0, 96, n))
    w = spline_obscurance(dem, SplineParams(n, n, delta + 0.05, 3.0), engine=engine)
    assert np.all(w[inside] == 1.0)
    w = spline_obscurance(dem, SplineParams(n, n, delta - 0.05, 3.0), engine=engine)
    np.testing.assert_allclose(w[inside], math.exp(-3.0 * 0.05), rtol=2e-7)


# ------------------------------------------------------------- C1 joins, cubic patches

def recovered_psi(dem, params, engine):
    """Psi at every pixel: the float64 depth (numpy) or, for the fused numba kernel that
    only returns W, Psi = Phi + C - ln(W) / k (C below every depth, so W never saturates)."""
    if engine == "numpy":
        pivots = spline_pivots(dem, None, params, engine="numpy")
        return dem + spline_depth(dem, None, pivots, params)
    w = spline_obscurance(dem, params, engine="numba").astype(np.float64)
    assert np.all((w > 0) & (w < 1))
    return dem + params.offset - np.log(w) / params.decay


def join_mismatch(psi_line: np.ndarray, pivots: np.ndarray, n: int):
    """Along one line of pixels: fit a cubic to the n pixel centres of every interval
    between consecutive pivots, and return the largest cubic-fit residual and the largest
    jumps in value and in first derivative where adjacent intervals meet."""
    centres = np.arange(psi_line.size) + 0.5
    fits, residual = [], 0.0
    for p0, p1 in zip(pivots[:-1], pivots[1:]):
        sel = (centres >= p0) & (centres < p1)
        assert sel.sum() == n
        s = centres[sel] - p1                     # local coordinate, 0 at the right pivot
        coef = np.polyfit(s, psi_line[sel], 3)
        residual = max(residual, float(np.max(np.abs(np.polyval(coef, s) - psi_line[sel]))))
        fits.append((coef, p1))
    value_jump = slope_jump = 0.0
    for (left, p1), (right, p2) in zip(fits[:-1], fits[1:]):
        # left is in coordinates x - p1, right in x - p2: compare at x = p1
        lv, ld = np.polyval(left, 0.0), np.polyval(np.polyder(left), 0.0)
        rv, rd = np.polyval(right, p1 - p2), np.polyval(np.polyder(right), p1 - p2)
        value_jump = max(value_jump, abs(lv - rv))
        slope_jump = max(slope_jump, abs(ld - rd))
    return residual, value_jump, slope_jump


@pytest.mark.parametrize("piece", [(8, 8), (7, 11), (5, 6)])
@pytest.mark.parametrize("engine", ENGINES)
def test_spline_is_cubic_between_pivots_and_joins_with_continuous_slope(piece, engine):
    """On rough terrain Psi, along every row and column, is one cubic per interval between
    pivot centres, and neighbouring cubics meet with equal value and slope (C1): the true
    residuals and jumps are 0, only rounding remains.

    Catches: bilinear interpolation (slope jumps at every pivot), Catmull-Rom-like tangents
    that differ on either side, a wrong interval index (two cubics in one interval), the
    pivot lattice off by a pixel or half a pixel, a cross term that differs between
    neighbouring patches.
    """
    nx, ny = piece
    dem = fractal_terrain(100, 123, seed=11, relief=20.0).astype(np.float64)
    params = SplineParams(nx, ny, -30.0, 1.0)
    psi = recovered_psi(dem, params, engine)
    tol = 1e-9 if engine == "numpy" else 2e-5        # W is float32: ln W to ~1e-7
    for axis, n, length in ((1, nx, dem.shape[1]), (0, ny, dem.shape[0])):
        pivots = whole_piece_pivots(0, length, n)
        lines = psi if axis == 1 else psi.T
        # the lines between the outermost whole-piece pivots of the other axis
        other = interior(0, dem.shape[0] if axis == 1 else dem.shape[1], ny if axis == 1 else nx)
        worst = np.max([join_mismatch(line, pivots, n) for line in lines[other]], axis=0)
        residual, value_jump, slope_jump = worst
        assert residual < tol and value_jump < tol and slope_jump < tol, (axis, worst)


# ------------------------------------------------ an independent reference: lstsq + scipy

def reference_psi(dem: np.ndarray, nx: int, ny: int, origin: tuple[int, int]):
    """Psi from first principles on the interior: per-piece planes by ``np.linalg.lstsq``,
    the surface by scipy's ``CubicHermiteSpline`` (values and slopes, twist 0: along each
    pivot column the x-slope is Hermite-interpolated with zero y-derivative).

    Returns (psi, row mask, column mask, planes) with psi on the interior block.
    """
    rows, cols = dem.shape
    py = whole_piece_pivots(origin[0], rows, ny)
    px = whole_piece_pivots(origin[1], cols, nx)
    value = np.empty((py.size, px.size))
    gx = np.empty_like(value)
    gy = np.empty_like(value)
    for j, yc in enumerate(py):
        r0 = int(yc - ny / 2.0)
        for i, xc in enumerate(px):
            c0 = int(xc - nx / 2.0)
            yy, xx = np.mgrid[r0:r0 + ny, c0:c0 + nx] + 0.5
            design = np.column_stack([np.ones(yy.size), (xx - xc).ravel(), (yy - yc).ravel()])
            (value[j, i], gx[j, i], gy[j, i]), *_ = np.linalg.lstsq(
                design, dem[r0:r0 + ny, c0:c0 + nx].ravel(), rcond=None)
    row_mask, col_mask = interior(origin[0], rows, ny), interior(origin[1], cols, nx)
    y = np.arange(rows)[row_mask] + 0.5
    x = np.arange(cols)[col_mask] + 0.5
    along = CubicHermiteSpline(py, value, gy, axis=0)(y)                  # (y, pivot col)
    along_dx = CubicHermiteSpline(py, gx, np.zeros_like(gx), axis=0)(y)
    psi = CubicHermiteSpline(px, along.T, along_dx.T, axis=0)(x).T        # (y, x)
    return psi, row_mask, col_mask, (value, gx, gy)


@pytest.mark.parametrize("piece, origin", [((8, 8), (0, 0)), ((7, 11), (5, 13)),
                                           ((12, 5), (-3, 7)), ((3, 4), (1, 2))])
@pytest.mark.parametrize("engine", ENGINES)
def test_matches_lstsq_planes_and_scipy_hermite(piece, origin, engine):
    """Planes, pivots and W on rough terrain equal a from-scratch reference.

    Catches: any change to the plane fit (weights, centring, slopes per pixel vs per piece),
    to the Hermite basis or its tangent scaling (bilinear included), to the twist term, to
    the pivot positions, the lattice origin or k/C, for either engine.
    """
    nx, ny = piece
    dem = fractal_terrain(90, 110, seed=5, relief=30.0).astype(np.float64)
    params = SplineParams(nx, ny, -1.0, 0.3)
    psi, row_mask, col_mask, (value, gx, gy) = reference_psi(dem, nx, ny, origin)

    pivots = spline_pivots(dem, None, params, origin, engine=engine)
    # the code's lattice has a ring of padding pieces; its whole pieces are an inner block
    j0 = (np.arange(pivots.value.shape[0]) * ny + pivots.top + ny / 2.0).tolist().index(
        whole_piece_pivots(origin[0], dem.shape[0], ny)[0])
    i0 = (np.arange(pivots.value.shape[1]) * nx + pivots.left + nx / 2.0).tolist().index(
        whole_piece_pivots(origin[1], dem.shape[1], nx)[0])
    block = (slice(j0, j0 + value.shape[0]), slice(i0, i0 + value.shape[1]))
    np.testing.assert_allclose(pivots.value[block], value, rtol=0, atol=1e-9)
    np.testing.assert_allclose(pivots.slope_x[block], gx, rtol=0, atol=1e-11)
    np.testing.assert_allclose(pivots.slope_y[block], gy, rtol=0, atol=1e-11)

    expected = np.exp(-0.3 * np.maximum(psi - dem[np.ix_(row_mask, col_mask)] + 1.0, 0.0))
    w = spline_obscurance(dem, params, lattice_origin=origin, engine=engine)
    np.testing.assert_allclose(w[np.ix_(row_mask, col_mask)], expected, rtol=3e-7, atol=1e-9)
    if engine == "numpy":
        depth = spline_depth(dem, None, pivots, params)[np.ix_(row_mask, col_mask)]
        np.testing.assert_allclose(depth, psi - dem[np.ix_(row_mask, col_mask)], atol=1e-9)


# ------------------------------------------------------ the closed form end to end (CLI)

@pytest.mark.parametrize("unit, metres_per_unit", [("m", 1.0), ("ft", 0.3048)])
def test_paraboloid_through_the_cli_in_map_units(tmp_path, unit, metres_per_unit):
    """``obscurance run --method spline`` on a paraboloid stored in metres or feet, on
    10 m x 20 m pixels, with the piece, C and k in metres: W = exp(-k (delta - C)) in the
    interior, delta from the piece size in pixels (80 m = 8 x 4 px) and the curvatures in
    metres per pixel^2.

    Catches: C or k not converted from metres to the DEM's feet, the piece converted to
    pixels with the wrong axis' pixel size, the lattice origin of the file's grid lost, the
    file pipeline's windows or crops disturbing the interior.
    """
    import rasterio
    from click.testing import CliRunner
    from rasterio.transform import from_origin

    from obscurance.cli import main
    from obscurance.engine.tiling import global_origin

    from conftest import write_dem

    rows, cols, a, b = 203, 151, 0.02, 0.05        # metres per pixel^2 along columns, rows
    nx, ny = 8, 4
    delta = a * (nx * nx - 1) / 12.0 + b * (ny * ny - 1) / 12.0
    transform = from_origin(500_030.0, 5_200_060.0, 10.0, 20.0)
    dem_m = paraboloid(rows, cols, a, b)
    stored = (dem_m / metres_per_unit).astype(np.float32)
    src = write_dem(tmp_path / f"dem_{unit}.tif", stored, units=unit, transform=transform)
    # The file holds float32 heights: each is off by up to `rounding` metres, which moves a
    # pivot's value by at most that, Psi by at most about twice that, L by three times.
    rounding = float(np.max(np.abs(stored.astype(np.float64) * metres_per_unit - dem_m)))
    out = tmp_path / "w.tif"
    result = CliRunner().invoke(main, [
        "run", str(src), str(out), "--method", "spline", "--piece-size", "80m",
        "--offset", "-0.5m", "--decay", "0.7/m", "--dtype", "float32", "--block-size", "64",
        "-j", "2", "-q"])
    assert result.exit_code == 0, result.output
    with rasterio.open(out) as dst:
        w = dst.read(1)
    origin = global_origin(transform)
    inside = np.ix_(interior(origin[0], rows, ny), interior(origin[1], cols, nx))
    np.testing.assert_allclose(w[inside], math.exp(-0.7 * (delta + 0.5)),
                               rtol=0.7 * 4 * rounding + 2e-7)
