"""Tests for the horizon-based obscurance kernel (obscurance.methods.horizon)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from obscurance.methods.horizon import horizon_halo_px, horizon_obscurance

from conftest import SHARED_DEMS

SLO = SHARED_DEMS / "slo_ptuj_lidar1m_1000.tif"


def run(dem, valid=None, dx=1.0, dy=1.0, z_to_m=1.0, radius=10.0, directions=16, decay=0.05,
        algorithm="pyramid"):
    dem = np.asarray(dem)
    if valid is None:
        valid = np.ones(dem.shape, bool)
    dx_m = np.broadcast_to(np.asarray(dx, dtype=np.float64), (dem.shape[0],)).copy()
    return horizon_obscurance(dem, valid, dx_m, dy, z_to_m, radius, directions, decay,
                              algorithm=algorithm)


ALGORITHMS = pytest.mark.parametrize("algorithm", ["exact", "pyramid"])


def smooth_terrain(rows, cols, seed=0, n_bumps=25, dtype=np.float32):
    """Sum of Gaussian bumps and pits (heights in metres for 1 m pixels)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:rows, 0:cols].astype(np.float64)
    z = np.zeros((rows, cols))
    for _ in range(n_bumps):
        cy, cx = rng.uniform(0, rows), rng.uniform(0, cols)
        sig = rng.uniform(2.0, 8.0)
        amp = rng.uniform(-6.0, 6.0)
        z += amp * np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * sig * sig))
    return (z + 100.0).astype(dtype)


def pit(R, D, margin=12):
    n = 2 * (R + margin) + 1
    yy, xx = np.mgrid[0:n, 0:n] - (R + margin)
    z = np.where(np.hypot(yy, xx) < R, -float(D), 0.0)
    return z, R + margin  # dem, index of the centre


# --------------------------------------------------------------------------- planes


@pytest.mark.parametrize("decay", [0.0, 0.05, 3.0])
def test_flat_plane_is_one(decay):
    W = run(np.full((40, 50), 123.25, np.float32), radius=15.0, decay=decay)
    assert W.dtype == np.float32 and W.shape == (40, 50)
    np.testing.assert_allclose(W, 1.0, atol=1e-5)


@pytest.mark.parametrize("dx,dy", [(1.0, 1.0), (2.5, 1.0), (0.7, 1.3)])
@pytest.mark.parametrize("directions", [7, 16])
def test_tilted_plane_is_one(dx, dy, directions):
    rows, cols = 45, 38
    yy, xx = np.mgrid[0:rows, 0:cols].astype(np.float64)
    # east coordinate xx*dx, north coordinate -yy*dy; steep in both axes
    z = 0.8 * xx * dx - 1.7 * (-yy * dy) + 500.0
    W = run(z, dx=dx, dy=dy, radius=12.0, directions=directions, decay=0.2)
    np.testing.assert_allclose(W, 1.0, atol=1e-5)


def test_tilted_plane_geographic_rows_and_feet():
    """dx varies per row; slope along the rows only (a true plane then)."""
    rows, cols = 40, 30
    dx = np.linspace(0.6, 0.9, rows)
    yy = np.mgrid[0:rows, 0:cols][0].astype(np.float64)
    z_ft = (2.0 * yy * 1.0 + 1000.0) / 0.3048  # rises southwards, in feet
    valid = np.ones(z_ft.shape, bool)
    W = horizon_obscurance(z_ft.astype(np.float32), valid, dx, 1.0, 0.3048, 8.0, 16, 0.1)
    np.testing.assert_allclose(W, 1.0, atol=1e-5)


# ----------------------------------------------------------------------- closed forms


def v_valley(gamma_deg, rows=61, half=20, dx=1.0):
    c0 = half
    x_m = (np.arange(2 * half + 1) - c0) * dx
    z = np.abs(x_m) * math.tan(math.radians(gamma_deg))
    return np.repeat(z[None, :], rows, axis=0), rows // 2, c0


@pytest.mark.parametrize("gamma_deg", [20.0, 45.0, 70.0])
@pytest.mark.parametrize("decay", [0.0, 0.05, 1.0])
def test_v_valley_floor_discrete_closed_form(gamma_deg, decay):
    """At the floor of a V valley (walls along the rows) the walls pass through P.

    Rays below a wall hit it at L = 0 (rho = 0), rays above are free
    (rho = 1), so W does not depend on k.  In azimuth phi the wall elevation
    tangent is tan(gamma) |sin(phi)| and, with the tangent plane horizontal,
    W = mean_phi 1 / (1 + tan^2(gamma) sin^2(phi)).
    """
    dem, r0, c0 = v_valley(gamma_deg)
    for n in (4, 16, 33):
        W = run(dem, radius=15.0, directions=n, decay=decay)
        phi = 2 * np.pi * np.arange(n) / n
        expected = np.mean(1.0 / (1.0 + math.tan(math.radians(gamma_deg)) ** 2 * np.sin(phi) ** 2))
        assert W[r0, c0] == pytest.approx(expected, abs=1e-6)


@pytest.mark.parametrize("gamma_deg", [15.0, 40.0, 65.0])
def test_v_valley_floor_converges_to_cos_gamma(gamma_deg):
    """Continuum: (1/2pi) int dphi / (1 + tan^2 g sin^2 phi) = cos(gamma)."""
    dem, r0, c0 = v_valley(gamma_deg, rows=21, half=8, dx=0.5)
    errs = []
    for n in (4, 8, 64):
        W = run(dem, dx=0.5, radius=3.0, directions=n, decay=0.3)
        errs.append(abs(float(W[r0, c0]) - math.cos(math.radians(gamma_deg))))
    assert errs[-1] < 1e-6
    assert errs[-1] <= errs[1] <= errs[0]


def pit_closed_form(R, D, k):
    """Centre of a cylindrical pit (radius R, depth D, vertical walls).

    Rays above the rim, elevation > beta = atan(D/R), are free; rays below
    hit the wall at L = R / cos(alpha).  With u = 1/cos(alpha):
    W = 1 - 2 int_0^beta exp(-k R / cos a) sin a cos a da
      = 1 - 2 [E3(kR) - cos^2(beta) E3(kR / cos(beta))],
    and for k -> 0, W = cos^2(beta) = 1 - sin^2(beta).
    """
    from scipy.special import expn

    cb = R / math.hypot(R, D)
    if k == 0:
        return cb * cb
    return 1.0 - 2.0 * (expn(3, k * R) - cb * cb * expn(3, k * R / cb))


@ALGORITHMS
@pytest.mark.parametrize("k", [0.0, 0.01, 0.05, 0.2])
def test_cylindrical_pit_centre(k, algorithm):
    """The pixelated rim lies between R - 1/2 and R + 1 from the centre (beyond the
    pyramid's exact samples: its far cells hold the rim's nearest pixel, so the horizon is
    the same). The pyramid places a far hit on the straight terrain between two far samples,
    which at 32-64 px are 8 px apart: a wall's foot up to 8 px early."""
    R, D = 40, 40
    dem, c = pit(R, D)
    W = float(run(dem, radius=1.5 * R, directions=32, decay=k, algorithm=algorithm)[c, c])
    early = 8.0 if algorithm == "pyramid" else 0.0
    lo, hi = sorted((pit_closed_form(R - 0.5 - early, D, k), pit_closed_form(R + 1.0, D, k)))
    assert lo - 1e-4 <= W <= hi + 1e-4
    assert W == pytest.approx(pit_closed_form(R, D, k), abs=0.015)


@ALGORITHMS
def test_cylindrical_pit_converges_with_size(algorithm):
    errs = []
    for R in (10, 20, 80):
        dem, c = pit(R, R * 0.6)
        W = run(dem, radius=1.5 * R, directions=32, decay=0.5 / R, algorithm=algorithm)
        errs.append(abs(float(W[c, c]) - pit_closed_form(R, 0.6 * R, 0.5 / R)))
    assert errs[2] < errs[1] < errs[0]
    assert errs[2] < 0.003


def test_wall_to_the_north_is_seen_by_azimuth_zero():
    """Azimuth 0 is north = decreasing row index; k = 0 so only the angle counts."""
    z = np.zeros((41, 41))
    z[10, :] = 5.0  # wall 10 rows north of the centre (20, 20)
    W = run(z, radius=15.0, directions=4, decay=0.0)
    t = 5.0 / 10.0
    # sum of T over 4 azimuths with s = 0 is 2; the north band weighs (1 - 1/(1+t^2)) / 2
    assert W[20, 20] == pytest.approx(1.0 - 0.25 * t * t / (1.0 + t * t), abs=1e-6)
    zs = np.flipud(z)  # the same wall to the south: same W by symmetry
    assert run(zs, radius=15.0, directions=4, decay=0.0)[20, 20] == pytest.approx(W[20, 20], abs=1e-7)
    # a wall beyond the radius is not seen
    assert run(z, radius=9.5, directions=4, decay=0.0)[20, 20] == pytest.approx(1.0, abs=1e-7)


# --------------------------------------------------------------- monotonicity, limits


def test_monotone_in_decay():
    z = smooth_terrain(50, 60, seed=1)
    prev = None
    for k in (0.0, 0.01, 0.1, 1.0, 10.0):
        W = run(z, radius=12.0, decay=k)
        assert np.all((W >= 0) & (W <= 1))
        if prev is not None:
            assert np.all(W >= prev - 1e-6)  # rho grows with k, so does W
            assert np.mean(W - prev) > 0
        prev = W


@ALGORITHMS
def test_monotone_in_radius_and_stable_beyond_pit(algorithm):
    z = smooth_terrain(60, 60, seed=2)
    prev = None
    for r in (2.0, 5.0, 10.0, 20.0):
        W = run(z, radius=r, decay=0.02, algorithm=algorithm)
        if prev is not None:
            assert np.all(W <= prev)  # more terrain can only obscure more
        prev = W
    dem, c = pit(15, 10, margin=40)
    w1 = run(dem, radius=20.0, directions=16, algorithm=algorithm)[c, c]
    w2 = run(dem, radius=50.0, directions=16, algorithm=algorithm)[c, c]
    assert w1 == w2  # nothing beyond the rim rises above it


def test_converges_with_directions():
    z = smooth_terrain(48, 48, seed=3, dtype=np.float64)
    Ws = {n: run(z, radius=15.0, directions=n, decay=0.05).astype(np.float64) for n in (8, 16, 32, 64, 128)}
    d = [np.mean(np.abs(Ws[b] - Ws[a])) for a, b in ((8, 16), (16, 32), (32, 64), (64, 128))]
    assert d[0] > d[1] > d[2] > d[3]
    assert d[3] < 0.2 * d[0]


# ------------------------------------------------------------------------- nodata


def test_nodata_is_nan_and_does_not_occlude():
    z = np.zeros((31, 31), np.float32)
    valid = np.ones(z.shape, bool)
    z[15, 18] = 50.0  # a tower next to the centre ...
    valid[15, 18] = False  # ... that is nodata
    z[3, 3] = np.nan  # NaN dem values are nodata too (valid says True)
    W = run(z, valid=valid, radius=10.0)
    assert np.isnan(W[15, 18]) and np.isnan(W[3, 3])
    assert np.isfinite(W[valid & np.isfinite(z)]).all()
    np.testing.assert_allclose(W[valid & np.isfinite(z)], 1.0, atol=1e-6)


def test_rays_pass_through_nodata():
    z = np.zeros((41, 41))
    z[8, :] = 6.0  # wall north of the centre (20, 20)
    valid = np.ones(z.shape, bool)
    valid[12:16, :] = False  # nodata strip between the centre and the wall
    W_gap = run(z, valid=valid, radius=15.0, directions=4, decay=0.0)
    W_ref = run(z, radius=15.0, directions=4, decay=0.0)
    assert W_gap[20, 20] < 0.99
    assert W_gap[20, 20] == pytest.approx(W_ref[20, 20], abs=1e-7)
    assert np.isnan(W_gap[12:16]).all()


@ALGORITHMS
def test_wall_right_behind_nodata_is_hit_at_its_own_distance(algorithm):
    """The sample before the wall is nodata: the rays of the band still hit the wall, at the
    wall's distance (x = d, L = d / cos of the band's middle angle), in pieces of at most
    0.1 rad (a band after a nodata sample once got no deficit at all)."""
    z = np.zeros((41, 41))
    z[10, :] = 5.0  # wall 10 rows north of the centre (20, 20): t = 0.5
    valid = np.ones(z.shape, bool)
    valid[11, :] = False  # the sample just before it is nodata
    ref = run(z, radius=15.0, directions=4, decay=0.0, algorithm=algorithm)[20, 20]
    gap = run(z, valid=valid, radius=15.0, directions=4, decay=0.0, algorithm=algorithm)[20, 20]
    assert gap == pytest.approx(ref, abs=1e-7) == 0.95  # k = 0: only the angle counts
    k = 0.05
    alpha = np.linspace(0.0, math.atan(0.5), math.ceil(math.atan(0.5) / 0.1) + 1)
    t = np.tan(alpha)
    weight = 0.5 / (1 + t[:-1] ** 2) - 0.5 / (1 + t[1:] ** 2)  # int t / (1 + t^2)^2 dt
    deficit = np.sum(weight * np.exp(-k * 10.0 / np.cos(0.5 * (alpha[:-1] + alpha[1:]))))
    W = run(z, valid=valid, radius=15.0, directions=4, decay=k, algorithm=algorithm)[20, 20]
    assert W == pytest.approx(1.0 - deficit / 2.0, abs=2e-6)  # sum of T over 4 azimuths: 2


@pytest.mark.parametrize("previous", [-np.inf, np.nan])
def test_band_after_nodata_hits_at_the_samples_distance(previous):
    """A band whose previous sample is no terrain (-inf: the far pair of an interpolation
    or an empty pyramid cell; NaN: the near one) is hit at the current sample's distance:
    weight * exp(-k d / cos(middle angle)). With -inf this once came out as 0."""
    from obscurance.methods._horizon_bands import band_deficit

    t0, t1, d, k = 0.2, 0.29, 12.0, 0.05
    f = np.float32
    got = band_deficit(f(t0), f(t1 - t0), f(0.0), f(previous), f(d), f(11.0), f(k))
    weight = 0.5 / (1 + t0 ** 2) - 0.5 / (1 + t1 ** 2)  # s = 0: int t / (1 + t^2)^2 dt
    middle = 0.5 * (math.atan(t0) + math.atan(t1))
    assert got == pytest.approx(weight * math.exp(-k * d / math.cos(middle)), rel=2e-6)


def test_the_bands_exponential_over_its_whole_range():
    """exp(x) of the band deficits (series times 2**n): relative error < 5e-7 on
    [-87, 0]; below -87 exp(-87); positive or NaN arguments exp(0)."""
    from obscurance._jit import njit
    from obscurance.methods._horizon_bands import _exp_neg32

    @njit
    def apply(xs, out):
        for i in range(xs.shape[0]):
            out[i] = _exp_neg32(xs[i])

    xs = -np.linspace(0.0, 87.0, 400_001).astype(np.float32)
    out = np.empty_like(xs)
    apply(xs, out)
    assert np.max(np.abs(out / np.exp(xs.astype(np.float64)) - 1.0)) < 5e-7
    odd = np.array([-200.0, -np.inf, 3.0, np.nan], np.float32)
    apply(odd, out[:4])
    np.testing.assert_allclose(out[:4], [math.exp(-87.0)] * 2 + [1.0, 1.0], rtol=1e-6)


def test_all_nodata_and_tiny_arrays():
    z = np.ones((5, 4))
    assert np.isnan(run(z, valid=np.zeros(z.shape, bool))).all()
    assert run(np.ones((1, 1)), radius=5.0)[0, 0] == pytest.approx(1.0)
    assert run(np.zeros((0, 3)), radius=5.0).shape == (0, 3)
    assert run(np.arange(6.0).reshape(1, 6), radius=0.0)[0, 2] == 1.0  # no samples


# ------------------------------------------------------------ tiling, determinism


def test_tiled_equals_untiled_bit_for_bit():
    rows, cols = 83, 71
    rng = np.random.default_rng(7)
    z = smooth_terrain(rows, cols, seed=4) + rng.normal(0, 0.3, (rows, cols)).astype(np.float32)
    valid = rng.random((rows, cols)) > 0.03
    dx = np.linspace(0.9, 1.25, rows)  # geographic-like: per-row pixel width
    dy, radius, ndir, k = 1.1, 9.7, 12, 0.07
    full = horizon_obscurance(z, valid, dx, dy, 1.0, radius, ndir, k)
    tiled = np.full_like(full, -1.0)
    th, tw = 19, 23  # does not divide 83 x 71
    for r0 in range(0, rows, th):
        for c0 in range(0, cols, tw):
            r1, c1 = min(rows, r0 + th), min(cols, c0 + tw)
            hx, hy = horizon_halo_px(radius, float(dx[max(0, r0 - 20):r1 + 20].min()), dy)
            R0, R1 = max(0, r0 - hy), min(rows, r1 + hy)
            C0, C1 = max(0, c0 - hx), min(cols, c1 + hx)
            w = horizon_obscurance(z[R0:R1, C0:C1], valid[R0:R1, C0:C1], dx[R0:R1], dy, 1.0, radius, ndir, k)
            tiled[r0:r1, c0:c1] = w[r0 - R0:r1 - R0, c0 - C0:c1 - C0]
    assert np.array_equal(full, tiled, equal_nan=True)


def test_wide_rows_with_many_bands_do_not_depend_on_the_window():
    """Rows wide enough that a direction's bands overflow the band buffer several times (it
    is evaluated and emptied mid-row), cut into column windows that split 64-pixel words:
    each pixel's deficit must not depend on where the buffer was emptied or on its
    neighbours, for both algorithms."""
    rng = np.random.default_rng(11)
    rows, cols = 9, 3001
    z = rng.normal(0.0, 2.0, (rows, cols)).astype(np.float32)  # rough: many records a ray
    valid = rng.random((rows, cols)) > 0.02
    dx = np.full(rows, 1.0)
    for algorithm in ("pyramid", "exact"):
        full = horizon_obscurance(z, valid, dx, 1.0, 1.0, 40.0, 16, 0.05, algorithm=algorithm)
        parts = [horizon_obscurance(z, valid, dx, 1.0, 1.0, 40.0, 16, 0.05,
                                    crop=(slice(0, rows), slice(c0, c1)), algorithm=algorithm)
                 for c0, c1 in ((0, 70), (70, 1999), (1999, 3001))]
        assert np.array_equal(full, np.hstack(parts), equal_nan=True)
        assert np.isfinite(full[valid]).all() and np.isnan(full[~valid]).all()


def test_thread_count_and_row_blocks_do_not_change_the_result():
    """Threads take blocks of rows as they go; with any thread count, and a crop whose rows
    start inside the array (the output is offset), every row lands in its place unchanged."""
    rows, cols = 61, 47
    z = smooth_terrain(rows, cols, seed=12)
    valid = np.ones(z.shape, bool)
    dx = np.full(rows, 1.0)
    crop = (slice(5, 58), slice(3, 44))
    one = horizon_obscurance(z, valid, dx, 1.0, 1.0, 12.0, 16, 0.05, crop=crop, threads=1)
    whole = horizon_obscurance(z, valid, dx, 1.0, 1.0, 12.0, 16, 0.05, threads=1)
    assert np.array_equal(one, whole[crop])
    for threads in (2, 3, 5, 64):
        got = horizon_obscurance(z, valid, dx, 1.0, 1.0, 12.0, 16, 0.05, crop=crop,
                                 threads=threads)
        assert np.array_equal(got, one), threads


def test_inputs_unmodified_and_read_only_ok():
    z = smooth_terrain(30, 30, seed=6)
    z[4, 4] = np.nan
    valid = np.ones(z.shape, bool)
    valid[10, 10] = False
    dx = np.full(30, 1.0)
    copies = [a.copy() for a in (z, valid, dx)]
    for a in (z, valid, dx):
        a.flags.writeable = False
    W = horizon_obscurance(z, valid, dx, 1.0, 1.0, 8.0, 16, 0.1)
    for a, b in zip((z, valid, dx), copies):
        assert np.array_equal(a, b, equal_nan=True)
    assert np.isnan(W[10, 10]) and np.isnan(W[4, 4])


def test_int_dem_and_z_scale():
    """An int16 DEM in decimetres equals the float DEM in metres."""
    z = np.round(smooth_terrain(30, 30, seed=8) * 10).astype(np.int16)
    a = run(z, z_to_m=0.1, radius=8.0)
    b = run(z.astype(np.float64) * 0.1, radius=8.0)
    np.testing.assert_allclose(a, b, atol=1e-6)


# ---------------------------------------------------------------------- API checks


def test_halo():
    assert horizon_halo_px(100.0, 1.0, 1.0, "exact") == (100, 100)
    assert horizon_halo_px(10.0, 0.3, 2.0, "exact") == (34, 5)
    assert horizon_halo_px(0.0, 1.0, 1.0) == (1, 1)
    # the far field's windows reach half their width beyond a sample, plus one (level 2,
    # windows of 4 px, at 100 px)
    assert horizon_halo_px(100.0, 1.0, 1.0) == (103, 103)
    assert horizon_halo_px(800.0, 1.0, 1.0) == (800 + 17, 800 + 17)  # level 5: 32 px
    assert horizon_halo_px(100.0, 1.0, 1.0, near_px=20, per_octave=10) == (105, 105)
    assert horizon_halo_px(10.0, 1.0, 1.0) == (10, 10)  # within the exact samples
    with pytest.raises(ValueError):
        horizon_halo_px(10.0, 1.0, 1.0, "fast")
    with pytest.raises(ValueError):
        horizon_halo_px(10.0, 0.0, 1.0)


def test_bad_arguments():
    z = np.zeros((4, 4))
    v = np.ones((4, 4), bool)
    with pytest.raises(ValueError):
        horizon_obscurance(z, v[:3], np.ones(4), 1.0, 1.0, 5.0, 8, 0.1)
    with pytest.raises(ValueError):
        horizon_obscurance(z, v, np.ones(3), 1.0, 1.0, 5.0, 8, 0.1)
    with pytest.raises(ValueError):
        horizon_obscurance(z, v, np.ones(4), 1.0, 1.0, 5.0, 0, 0.1)
    with pytest.raises(ValueError):
        horizon_obscurance(z, v, np.ones(4), 1.0, 1.0, 5.0, 8, -1.0)


# -------------------------------------------------------------------- real terrain


@pytest.mark.skipif(not SLO.exists(), reason="shared DEMs not available")
def test_slo_ptuj_crop_turned_and_mirrored_gives_w_turned_and_mirrored():
    """On real lidar terrain (square pixels, 16 azimuths: a set that a quarter turn and a
    mirror map onto itself), W of the turned or mirrored DEM is W turned or mirrored, and the
    terrain is shaded (not trivially open). Catches (checked by mutation): azimuths shifted
    a quarter step, a ray direction stretched along one axis; and anything else that treats
    rows and columns, or one half of the circle, differently (the test it replaces checked
    only that W lies in [0, 1])."""
    rasterio = pytest.importorskip("rasterio")
    from rasterio.windows import Window

    with rasterio.open(SLO) as ds:
        dem = ds.read(1, window=Window(400, 300, 200, 200)).astype(np.float32)
        res = abs(ds.transform.a)
    kw = dict(dx=res, dy=res, radius=30.0, directions=16, decay=0.05, algorithm="exact")
    W = run(dem, **kw)
    assert W.shape == (200, 200) and W.dtype == np.float32
    assert 0.5 < W.mean() < 0.999 and W.std() > 1e-3
    np.testing.assert_allclose(run(np.rot90(dem).copy(), **kw), np.rot90(W), atol=2e-6)
    np.testing.assert_allclose(run(np.fliplr(dem).copy(), **kw), np.fliplr(W), atol=2e-6)
