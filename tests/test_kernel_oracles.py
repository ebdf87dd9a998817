"""Small, fast oracles of the compiled kernels: closed forms and brute force from the
definitions, on DEMs of a few hundred pixels.

These are the selection the mutation tester runs against each kernel module with
``NUMBA_DISABLE_JIT=1`` (docs/testing.md, "Mutation testing"): each test takes well under a
second compiled and a few seconds as Python, and each was kept because it kills mutants the
rest of that selection let through. Nothing here compares the code with itself:

* the horizon integral: W = 1 on every unobstructed tilted plane (the projected-solid-angle
  normaliser of the tangent plane: its ``s atan(s)`` term); W against the brute-force
  quadrature of :mod:`oracles.quadrature` at tilted points that see a step and a valley;
  the sky-view closed form of a pit (k = 0);
* the sky: tilted open planes (uniform and overcast, by quadrature), a square pit, horizon
  tangents of a cliff, the pyramid's far field (the relief's kernels:
  tests/test_relief_oracles.py);
* the multiscale method's tapered planes against a weighted least-squares fit written from
  its definition (numpy's ``lstsq`` over the piece and its 8 neighbours, taper weights).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from oracles.quadrature import reference_obscurance
from scipy import integrate
from scipy.integrate import quad

from obscurance.methods.horizon import horizon_obscurance


def horizon_w(dem, points, radius_px, decay, algorithm, directions=32, dx=1.0, dy=1.0,
              valid=None):
    dem = np.asarray(dem, dtype=np.float64)
    rows, cols = zip(*points)
    r0, c0 = min(rows), min(cols)
    crop = (slice(r0, max(rows) + 1), slice(c0, max(cols) + 1))
    ok = np.isfinite(dem) if valid is None else valid
    w = horizon_obscurance(dem, ok, np.full(dem.shape[0], float(dx)), float(dy), 1.0,
                           radius_px * min(dx, dy), directions, decay, crop=crop,
                           algorithm=algorithm)
    return np.array([w[r - r0, c - c0] for r, c in points], dtype=np.float64)


# ------------------------------------------------------------------------- horizon integral
@pytest.mark.parametrize("algorithm", ["exact", "pyramid"])
@pytest.mark.parametrize("gx, gy", [(0.6, 0.0), (0.0, -1.2), (0.5, 0.9), (-2.0, 0.7)])
def test_horizon_is_one_on_unobstructed_tilted_planes(algorithm, gx, gy):
    """No ray about a plane's normal meets the plane: W = 1 whatever its tilt. The visible
    part of each azimuth's band is weighted by the tangent plane's projected solid angle;
    an error in that normaliser (its ``s atan(s)`` term) moves W off 1 on a tilted plane."""
    y, x = np.mgrid[0:15, 0:15].astype(float)
    w = horizon_w(gx * x + gy * y, [(7, 7)], 6.0, 0.15, algorithm)
    assert w[0] == pytest.approx(1.0, abs=2e-4)


def _step_dem() -> tuple[np.ndarray, list[tuple[int, int]]]:
    y, x = np.mgrid[0:19, 0:19].astype(float)
    return 0.4 * x - 0.25 * y + np.where(x >= 12, 3.0, 0.0), [(9, 8), (7, 10), (11, 6)]


def _valley_dem() -> tuple[np.ndarray, list[tuple[int, int]]]:
    y, x = np.mgrid[0:19, 0:19].astype(float)
    return 0.8 * np.abs(x - 9.0) + 0.3 * y, [(9, 7), (8, 11)]


#: |W - reference| allowed at 32 azimuths and radius 7 px: the reference's own error at
#: 32 x 128 directions (< 2e-3 here), the azimuth rule (< 3e-3) and the exact march's
#: sampling (< 2e-3); the pyramid's far field is not reached within its exact samples.
SMALL_TOL = 0.008


@pytest.mark.parametrize("algorithm", ["exact", "pyramid"])
@pytest.mark.parametrize("case", [_step_dem, _valley_dem], ids=["step", "valley"])
def test_horizon_matches_quadrature_on_small_tilted_dems(algorithm, case):
    """Tilted P with an obstruction (a step beside a slope, a tilted V-valley), k = 0.3/px:
    the band weights, the normaliser and the decay all count; the reference marches rays
    through the bilinear terrain (tests/oracles/quadrature.py)."""
    dem, points = case()
    ref = reference_obscurance(dem, 1.0, 1.0, points, 7.0, 0.3, n_u=32, n_v=128, step_px=0.25)
    got = horizon_w(dem, points, 7.0, 0.3, algorithm)
    assert ref.min() < 0.97  # the obstruction is seen
    np.testing.assert_allclose(got, ref, atol=SMALL_TOL)


def _square_pit(n=17, a=5, height=4.0):
    """A flat floor inside a square of walls ``height`` high from half-width ``a`` out
    (``n x n`` px of 1 m), its centre ``c``, and the bounds of the sky-view factor there,
    ``mean(1 / (1 + (H / d)^2))`` over the azimuths with the walls at
    ``d = a' / max(|cos phi|, |sin phi|)``: ``a' = a - 1`` (the wall's foot) and ``a`` (its
    top edge)."""
    z = np.zeros((n, n))
    c = n // 2
    z[np.maximum(np.abs(np.arange(n)[:, None] - c), np.abs(np.arange(n)[None, :] - c)) >= a] \
        = height
    phi = (np.arange(4096) + 0.5) * 2 * math.pi / 4096
    edge = np.maximum(np.abs(np.cos(phi)), np.abs(np.sin(phi)))
    w_lo = float(np.mean(1.0 / (1.0 + (height * edge / (a - 1)) ** 2)))
    w_hi = float(np.mean(1.0 / (1.0 + (height * edge / a) ** 2)))
    return z, c, w_lo, w_hi


@pytest.mark.parametrize("algorithm", ["exact", "pyramid"])
def test_horizon_sky_view_of_a_square_pit(algorithm):
    """k = 0 (every hit hides its ray): W is the sky-view factor. At the centre of a pit
    whose rim is a square of walls H high at half-width a, every azimuth phi sees a horizon
    of elevation atan(H / d(phi)), d = a / max(|cos phi|, |sin phi|), so
    W = (1/2pi) int 1 / (1 + (H/d)^2) dphi."""
    z, c, w_lo, w_hi = _square_pit()
    w = horizon_w(z, [(c, c)], 9.0, 0.0, algorithm, directions=64)[0]  # the corners: 7.1 px
    assert w_lo - 0.01 <= w <= w_hi + 0.01, (w_lo, w, w_hi)
    assert w_hi - w_lo > 0.05 and 0.0 < w < 0.9
    # nodata on the floor beside P never occludes, nor makes P nodata: the same W
    holes = z.copy()
    holes[c, c + 1] = holes[c - 2, c] = np.nan
    got = horizon_w(holes, [(c, c), (c, c + 1)], 9.0, 0.0, algorithm, directions=64)
    assert got[0] == pytest.approx(w, abs=1e-6) and np.isnan(got[1])


def _band_definition(t0, t1, s, tp, d, dp, decay):
    """A band's deficit from its definition: the projected-solid-angle weight
    int_{t0}^{t1} (t - s) / (1 + t^2)^2 dt (scipy's quad) times exp(-decay L) of the band's
    middle-angle ray (tangent tan((atan t0 + atan t1) / 2)), L its 3-D distance to where it
    crosses the straight terrain from the previous sample (dp, tp dp) to the current one
    (d, t1 d); no previous terrain (tp = -inf): at the current sample."""
    weight = quad(lambda t: (t - s) / (1.0 + t * t) ** 2, t0, t1, epsabs=1e-13)[0]
    tm = math.tan(0.5 * (math.atan(t0) + math.atan(t1)))
    if np.isfinite(tp):  # y = tm x meets y = tp dp + (x - dp) (t1 d - tp dp) / (d - dp)
        slope = (t1 * d - tp * dp) / (d - dp)
        x = (tp * dp - slope * dp) / (tm - slope)
    else:
        x = d
    return max(weight, 0.0) * math.exp(-decay * x * math.sqrt(1.0 + tm * tm))


def test_band_deficits_follow_their_definition():
    """The closed-form band weight (the arctangent difference by its series, written
    without cancellation) and the float32 exponential, against the integral and math.exp,
    for bands below and above the tangent plane, near and far, with and without terrain
    before them."""
    from obscurance.methods._horizon_bands import band_deficits

    rng = np.random.default_rng(3)
    n = 400
    t0 = rng.uniform(-1.5, 2.0, n)
    dt = rng.uniform(1e-3, 0.09, n) * (1.0 + t0 * t0)  # at most ~SUB radians
    s = np.minimum(rng.uniform(-1.5, 1.5, n), t0 - 0.01)  # the band above the tangent plane
    d = rng.uniform(1.0, 40.0, n)
    dp = d * rng.uniform(0.6, 0.97, n)
    tp = np.where(rng.random(n) < 0.2, -np.inf, t0 - rng.uniform(0.0, 0.5, n))
    decay = 0.07
    f32 = [np.asarray(a, dtype=np.float32) for a in (t0, dt, s, tp, d, dp)]
    out = np.empty(n, np.float32)
    band_deficits(n, *f32, decay, out)
    t0, dt, s, tp, d, dp = (a.astype(np.float64) for a in f32)
    expected = np.array([_band_definition(t0[i], t0[i] + dt[i], s[i], tp[i], d[i], dp[i],
                                          decay) for i in range(n)])
    np.testing.assert_allclose(out, expected, rtol=2e-4, atol=1e-7)
    # far and strongly decayed (k L up to ~250, past float32's exponent range): no deficit
    band_deficits(n, *f32, 8.0, out)
    expected = np.array([_band_definition(t0[i], t0[i] + dt[i], s[i], tp[i], d[i], dp[i],
                                          8.0) for i in range(n)])
    np.testing.assert_allclose(out, expected, rtol=2e-4, atol=1e-30)


@pytest.mark.parametrize("paired", [False, True])
def test_tangent_weights_follow_their_definition(paired):
    """The unobstructed weight of an azimuth whose tangent plane rises at tangent s:
    T(s) = int_s^inf (t - s) / (1 + t^2)^2 dt (quad); paired, T(s) + T(-s)."""
    from obscurance.methods._horizon_bands import tangent_weights

    sv = np.array([-3.0, -1.0, -0.3, 0.0, 0.2, 0.7, 1.5, 4.0])

    def t_of(s):
        return quad(lambda t: (t - s) / (1.0 + t * t) ** 2, s, np.inf, epsabs=1e-13)[0]

    tsum = np.zeros(sv.size)
    tangent_weights(sv.size, sv, paired, True, tsum)
    expected = [t_of(x) + (t_of(-x) if paired else 0.0) for x in sv]
    np.testing.assert_allclose(tsum, expected, rtol=1e-9, atol=1e-12)


# ------------------------------------------------------------------------------------ sky
def _sky_at(z, point, model, radius, algorithm, directions=64, size=1):
    """The sky's illumination of the ``size`` x ``size`` pixels from ``point`` (one value if
    one pixel)."""
    from obscurance.methods.sky import sky_illumination

    z = np.asarray(z, float)
    crop = (slice(point[0], point[0] + size), slice(point[1], point[1] + size))
    s = sky_illumination(z, np.ones(z.shape, bool), np.ones(z.shape[0]), 1.0, 1.0, radius,
                         directions, (model,), (315.0, 45.0), algorithm=algorithm,
                         crop=crop)[0]
    return float(s[0, 0]) if size == 1 else s


@pytest.mark.parametrize("algorithm", ["exact", "pyramid"])
@pytest.mark.parametrize("slope_deg, azimuth_deg", [(20, 0), (40, 120), (55, 250)])
def test_sky_of_a_tilted_open_plane(slope_deg, azimuth_deg, algorithm):
    """A plane tilted by a sees the uniform sky's (1 + cos a) / 2; under the overcast sky
    (radiance (1 + 2 sin e) / 3, the flat plain's irradiance 7 pi / 9) the irradiance
    int L(e) (omega . n) cos(e) de dphi over the sky above the plane (e > 0 and
    e > atan(t cos(phi - azimuth))), by scipy's dblquad."""
    y, x = np.mgrid[0:15, 0:15].astype(float)
    t = math.tan(math.radians(slope_deg))
    az = math.radians(azimuth_deg)
    z = t * (x * math.sin(az) - y * math.cos(az))  # rises towards azimuth_deg
    uniform = (1.0 + math.cos(math.radians(slope_deg))) / 2.0
    np.testing.assert_allclose(_sky_at(z, (7, 7), "uniform", 6.0, algorithm, size=2,
                                       directions=256), uniform,
                               atol=4e-4)  # every pixel of a crop of several rows and columns
    normal = np.array([-t * math.sin(az), -t * math.cos(az), 1.0]) / math.hypot(t, 1.0)

    def irradiance(e, phi):
        omega = (math.cos(e) * math.sin(phi), math.cos(e) * math.cos(phi), math.sin(e))
        return (1 + 2 * math.sin(e)) / 3 * max(float(np.dot(omega, normal)), 0.0) * math.cos(e)

    overcast = integrate.dblquad(
        irradiance, 0.0, 2 * math.pi, lambda phi: max(0.0, math.atan(t * math.cos(phi - az))),
        math.pi / 2, epsabs=1e-9)[0] / (7 * math.pi / 9)
    assert _sky_at(z, (7, 7), "overcast", 6.0, algorithm, directions=256) == pytest.approx(
        overcast, abs=4e-4)


@pytest.mark.parametrize("azimuth_deg", [120, 250])
def test_sky_of_a_tilted_plane_through_the_far_field(azimuth_deg):
    """The pyramid's far field (beyond its 20 exact samples): a tilted open plane still
    sees (1 + cos a) / 2, within its far cells' bias (a window's highest pixel, up to a
    cell beside the ray, counts as on it)."""
    y, x = np.mgrid[0:71, 0:71].astype(float)
    t = math.tan(math.radians(35.0))
    az = math.radians(azimuth_deg)
    z = t * (x * math.sin(az) - y * math.cos(az))
    uniform = (1.0 + math.cos(math.radians(35.0))) / 2.0
    got = _sky_at(z, (34, 34), "uniform", 34.0, "pyramid", directions=32, size=3)
    np.testing.assert_allclose(got, uniform, atol=2e-3)
    w = horizon_w(z, [(34, 34), (34, 36), (35, 35)], 34.0, 0.1, "pyramid", directions=32)
    np.testing.assert_allclose(w, 1.0, atol=2e-3)


def test_horizon_tangents_of_a_step():
    """The horizon's elevation tangent (soft shadows' input), every azimuth, on a crop of
    several rows: towards a cliff H high whose face is D px away along the axis (flat
    ground), max over the ray's whole-pixel samples of H / d = H / D for the azimuth
    facing it; 0 (the flat ground's) for the azimuth away from it."""
    from obscurance.methods.horizon import azimuths
    from obscurance.methods.sky import horizon_tangents

    z = np.zeros((12, 24))
    z[:, 16:] = 5.0  # a cliff from column 16: D = 16 - c px east of column c
    sin_a, cos_a = azimuths(4)  # north, east, south, west
    tan = horizon_tangents(z, np.ones(12), 1.0, 1.0, 12.0, sin_a, cos_a,
                           crop=(slice(4, 8), slice(6, 10)), algorithm="exact")
    for c in range(6, 10):
        np.testing.assert_allclose(tan[1, :, c - 6], 5.0 / (16 - c), rtol=1e-6)
        np.testing.assert_allclose(tan[3, :, c - 6], 0.0, atol=1e-7)


def test_sky_of_a_long_row_is_each_pixels():
    """Rough terrain: a crop of a row gives each pixel the value it has alone (each pixel's
    own gradient and horizon, whatever its neighbours in the row)."""
    y, x = np.mgrid[0:11, 0:30].astype(float)
    z = 0.4 * x - 0.3 * y + 1.5 * np.sin(x / 2.0) * np.cos(y / 3.0)
    row = _sky_at(z, (5, 4), "overcast", 4.0, "pyramid", directions=16, size=20)[0]
    alone = [_sky_at(z, (5, 4 + i), "overcast", 4.0, "pyramid", directions=16)
             for i in range(0, 20, 3)]
    np.testing.assert_array_equal(row[::3], np.float32(alone))
    assert row.std() > 0.02


@pytest.mark.parametrize("algorithm", ["exact", "pyramid"])
def test_sky_of_a_square_pit(algorithm):
    """At the centre of a square pit (walls H high at half-width a, as the horizon's pit
    test), the uniform sky's illumination is the sky-view factor mean(1 / (1 + (H/d)^2))
    between the walls' foot and top."""
    z, c, w_lo, w_hi = _square_pit()
    s = _sky_at(z, (c, c), "uniform", 9.0, algorithm)
    assert w_lo - 0.01 <= s <= w_hi + 0.01, (w_lo, s, w_hi)


# ------------------------------------------------------------ the multiscale tapered planes
def _tapered_planes_lstsq(z, valid, ny, nx):
    """Each piece's plane z = level + gx u + gy v (u, v from the piece's centre, in pixels)
    by weighted least squares over the valid pixels of the piece and its 8 neighbours, a
    pixel of neighbour (a, b) weighted TAPS[a + 1] TAPS[b + 1] (taper of the method's
    definition: 1/2 the piece, 1/4 the pieces beside it per axis)."""
    taps = (0.25, 0.5, 0.25)
    py, px = z.shape[0] // ny, z.shape[1] // nx
    out = np.zeros((py, px, 4))
    rows, cols = np.mgrid[0:z.shape[0], 0:z.shape[1]]
    for j in range(py):
        for i in range(px):
            v = rows + 0.5 - (j + 0.5) * ny
            u = cols + 0.5 - (i + 0.5) * nx
            a = np.clip(rows // ny - j, -2, 2)
            b = np.clip(cols // nx - i, -2, 2)
            near = (np.abs(a) <= 1) & (np.abs(b) <= 1) & valid
            w = np.where(near, np.take(taps, np.clip(a + 1, 0, 2))
                         * np.take(taps, np.clip(b + 1, 0, 2)), 0.0)
            sw = np.sqrt(w[near])
            design = np.stack([np.ones(sw.size), u[near], v[near]], axis=1) * sw[:, None]
            coef = np.linalg.lstsq(design, z[near] * sw, rcond=None)[0]
            out[j, i] = (*coef, w.sum() / (nx * ny))
    return out


def test_tapered_planes_are_weighted_least_squares():
    """The compiled moment sums and tapered fit (and the numpy reference the method keeps)
    against a weighted least-squares fit from the definition, on rough terrain with holes,
    pieces of 4 x 3 pixels (unequal axes), edge pieces whose neighbours are missing."""
    from obscurance.methods import _tapered_kernels as t
    from obscurance.methods.spline import SplineParams
    from obscurance.methods.tapered_planes import TAPS, tapered_fit

    ny, nx, py, px = 3, 4, 5, 4
    rng = np.random.default_rng(7)
    z = rng.normal(size=(py * ny, px * nx)).cumsum(axis=0).cumsum(axis=1)
    valid = rng.random(z.shape) > 0.2
    expected = _tapered_planes_lstsq(z, valid, ny, nx)
    moments = t.piece_moments(np.where(valid, z, np.nan), valid, 0, 0, ny, nx, py, px)
    value, gx, gy = np.empty(py * px), np.empty(py * px), np.empty(py * px)
    usable, coverage = np.empty(py * px, np.bool_), np.empty(py * px)
    t.tapered_planes(moments, np.array(TAPS), ny, nx, 0.5, 1e-9, value, gx, gy, usable,
                     coverage)
    assert usable.all()
    got = np.stack([value, gx, gy, coverage], axis=1).reshape(py, px, 4)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)
    # the same pieces inside a larger window (rows and columns outside every piece: left out)
    big = np.full((py * ny + 4, px * nx + 5), 1e6)
    big_valid = np.ones(big.shape, bool)
    big[1:1 + py * ny, 2:2 + px * nx] = np.where(valid, z, np.nan)
    big_valid[1:1 + py * ny, 2:2 + px * nx] = valid
    moved = t.piece_moments(big, big_valid, -1, -2, ny, nx, py, px)
    np.testing.assert_allclose(moved, moments, rtol=1e-12, atol=1e-9)
    reference = tapered_fit(np.where(valid, z, 0.0), valid, SplineParams(piece_x=nx, piece_y=ny, offset=1.0, decay=0.1),
                            0.5, 1e-9)
    np.testing.assert_allclose(np.stack([reference[0], reference[1], reference[2],
                                         reference[4]], axis=-1), expected, rtol=1e-9,
                               atol=1e-9)


@pytest.mark.parametrize("t0, t1, tp", [(-0.8, 2.5, 0.1), (0.05, 0.12, -0.3), (-3.0, 6.0, -np.inf),
                                        (0.3, 1.9, 0.29)])
def test_split_band_pieces_follow_their_definition(t0, t1, tp):
    """A band (t0, t1] is cut into the fewest pieces of equal angle at most SUB radians; each
    piece but the last is given the part of the terrain segment from the previous sample
    (dp, tp dp) to the current one (d, t1 d) below its top ray, i.e. the horizontal distance
    where that ray crosses the segment (d for the last piece, and without terrain before)."""
    from obscurance.methods._horizon_bands import SUB, split_band

    d, dp, s = 9.0, 8.0, -0.2
    size = 64
    bufs = [np.zeros(size, np.float32) for _ in range(6)]
    n = split_band(0, t0, t1, s, tp, d, dp, *bufs)
    r0, rdt, rs, rp, rd, rdp = (b[:n].astype(np.float64) for b in bufs)
    angle = math.atan(t1) - math.atan(t0)
    assert n == math.ceil(angle / SUB - 1e-12)
    tops = r0 + rdt
    np.testing.assert_allclose(np.diff(np.arctan(np.concatenate([[t0], tops]))), angle / n,
                               rtol=1e-5)
    np.testing.assert_allclose(r0[0], t0, rtol=1e-6)
    np.testing.assert_allclose(r0[1:], tops[:-1], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(tops[-1], t1, rtol=1e-6)
    assert np.all(rs == np.float32(s)) and np.all(rdp == np.float32(dp))
    assert np.all((rp == np.float32(tp)) | (np.isinf(tp) & np.isinf(rp)))
    for j in range(n):
        if j == n - 1 or not np.isfinite(tp):
            want = d
        else:  # y = tr x meets the segment from (dp, tp dp) to (d, t1 d)
            slope = (t1 * d - tp * dp) / (d - dp)
            want = (tp * dp - slope * dp) / (tops[j] - slope)
        assert rd[j] == pytest.approx(want, rel=1e-5), j


@pytest.mark.parametrize("algorithm", ["exact", "pyramid"])
def test_horizon_of_a_long_row_is_each_pixels(algorithm):
    """A row of 70 pixels (two 64-pixel words of the kernel's bit masks) gives each pixel the
    W it has computed alone, which the oracles above check."""
    y, x = np.mgrid[0:9, 0:80].astype(float)
    dem = 0.3 * x - 0.2 * y + 2.0 * np.sin(x / 3.0) + np.where((x.astype(int) % 11) < 2, 2.5, 0)
    row = [(4, c) for c in range(5, 75)]
    together = horizon_w(dem, row, 4.0, 0.2, algorithm, directions=8)
    alone = [horizon_w(dem, [p], 4.0, 0.2, algorithm, directions=8)[0] for p in row[::7]]
    np.testing.assert_array_equal(together[::7], alone)
    assert together.min() < 0.95
