"""The spline method on arrays: analytic terrains, parameters as defined, tiling, edge cases."""

from __future__ import annotations

import numpy as np
import pytest

from obscurance.methods.spline import (SplineParams, fit_planes, spline_halo, spline_lattice,
                                       spline_obscurance)
from obscurance.engine.tiling import crop_slices
from rasterio.windows import Window

from conftest import fractal_terrain, window_like_pipeline


def plane(rows=97, cols=131, a=0.3, b=-0.7, c=50.0):
    y, x = np.mgrid[0:rows, 0:cols]
    return (c + a * x + b * y).astype(np.float64)


def test_plane_gives_one_everywhere():
    w = spline_obscurance(plane(), SplineParams(8, 8, 0.0, 0.5))
    np.testing.assert_allclose(w, 1.0, atol=1e-6)


def test_plane_with_negative_offset_gives_exp_kc():
    # L = 0 on a plane; with C < 0, L >= C so W = exp(-k (0 - C)) = exp(k C).
    k, c = 0.3, -2.0
    w = spline_obscurance(plane(), SplineParams(8, 8, c, k))
    np.testing.assert_allclose(w, np.exp(k * c), rtol=1e-5)


def test_plane_fit_is_exact_and_slopes_per_pixel():
    z = plane(64, 64, a=0.25, b=-0.5)
    m = np.ones(z.shape, bool)
    value, gx, gy, usable = fit_planes(z, m, SplineParams(8, 8, 0, 1))
    assert usable.all()
    np.testing.assert_allclose(gx, 0.25)
    np.testing.assert_allclose(gy, -0.5)
    # centre of piece (0, 0) is at pixel coordinate (4, 4) = pixel centre 3.5 + 0.5
    np.testing.assert_allclose(value[0, 0], 50 + 0.25 * 3.5 + -0.5 * 3.5)


def test_pit_darker_than_ridge():
    y, x = np.mgrid[0:96, 0:96].astype(float)
    bump = 5.0 * np.exp(-((x - 48) ** 2 + (y - 48) ** 2) / 30.0)
    params = SplineParams(16, 16, 0.0, 1.0)
    w_pit = spline_obscurance(100 - bump, params)
    w_ridge = spline_obscurance(100 + bump, params)
    assert w_pit[48, 48] < 0.5
    assert w_ridge[48, 48] == pytest.approx(1.0)


def test_decay_and_offset_behave_as_defined():
    dem = fractal_terrain(120, 150, seed=3)
    base = SplineParams(16, 16, 0.0, 0.2)
    w = spline_obscurance(dem, base)
    depth = -np.log(w) / 0.2  # max(L - 0, 0)
    # Doubling k squares W (W = exp(-k L+)).
    w2 = spline_obscurance(dem, SplineParams(16, 16, 0.0, 0.4))
    np.testing.assert_allclose(w2, w ** 2, rtol=1e-5, atol=1e-7)
    # A positive C spares depths below C entirely and shifts the rest.
    wc = spline_obscurance(dem, SplineParams(16, 16, 1.5, 0.2))
    expected = np.exp(-0.2 * np.maximum(depth - 1.5, 0))
    np.testing.assert_allclose(wc, expected, rtol=1e-4, atol=1e-5)
    # k = 0 gives W = 1.
    assert np.all(spline_obscurance(dem, SplineParams(16, 16, 0.0, 0.0)) == 1.0)


def test_input_not_modified(terrain):
    before = terrain.copy()
    valid = np.ones(terrain.shape, bool)
    valid[5:9, 5:9] = False
    valid_before = valid.copy()
    spline_obscurance(terrain, SplineParams(8, 8, -1, 0.1), valid=valid)
    assert np.array_equal(terrain, before)
    assert np.array_equal(valid, valid_before)


@pytest.mark.parametrize("piece", [(8, 8), (7, 11), (2, 3), (32, 32)])
@pytest.mark.parametrize("origin", [(0, 0), (5, 13), (-7, 3)])
@pytest.mark.parametrize("engine", ["numba", "numpy"])
def test_windows_equal_whole_array(terrain, piece, origin, engine):
    dem = terrain.copy()
    dem[40:52, 60:90] = np.nan  # a void
    params = SplineParams(piece[0], piece[1], -0.5, 0.3)
    whole = spline_obscurance(dem, params, lattice_origin=origin, engine=engine)
    rows, cols = dem.shape
    for window in (Window(0, 0, 37, 29), Window(100, 61, 53, 71), Window(290, 180, 27, 23),
                   Window(5, 190, 300, 13)):
        sub, src, lat = window_like_pipeline(dem, window, spline_halo(params),
                                             spline_lattice(params), origin)
        part = spline_obscurance(sub, params, lattice_origin=lat, engine=engine)[
            crop_slices(window, src)]
        expected = whole[crop_slices(window, Window(0, 0, cols, rows))]
        assert np.array_equal(part, expected, equal_nan=True)


def test_nodata_is_nan_and_only_there(terrain):
    valid = np.ones(terrain.shape, bool)
    valid[10:30, 10:40] = False
    w = spline_obscurance(terrain, SplineParams(16, 16, 0, 0.2), valid=valid)
    assert np.array_equal(np.isnan(w), ~valid)


def test_all_nodata():
    w = spline_obscurance(np.full((20, 30), np.nan), SplineParams(4, 4, 0, 1))
    assert np.isnan(w).all()


@pytest.mark.parametrize("shape", [(3, 3), (1, 50), (50, 1), (2, 2), (5, 7)])
@pytest.mark.parametrize("engine", ["numba", "numpy"])
def test_tiny_rasters_on_a_plane_give_exp_kc(shape, engine):
    """A tilted plane has L = 0 wherever Psi is defined (planes, their extrapolation into
    missing pivots and the Hermite surface all reproduce a plane) and L = 0 by definition
    where it is not (too few pixels for any piece): W = exp(k C) exactly, whatever the size.

    Catches: NaN or garbage from degenerate pieces, a wrong extrapolation of filled pivots,
    an undefined Psi treated as anything but L = 0, C's sign flipped.
    """
    rows, cols = shape
    dem = (3.0 * np.arange(rows)[:, None] - 2.0 * np.arange(cols)[None, :] + 40.0)
    w = spline_obscurance(dem.astype(np.float32), SplineParams(2, 2, -0.5, 1.0), engine=engine)
    assert w.shape == shape
    np.testing.assert_allclose(w, np.exp(-0.5), rtol=2e-6)


def test_isolated_specks_get_defined_values():
    dem = np.full((64, 64), np.nan, np.float32)
    dem[10, 10] = 5.0
    dem[40:60, 40:60] = fractal_terrain(20, 20)
    w = spline_obscurance(dem, SplineParams(8, 8, -1.0, 0.5))
    assert w[10, 10] == pytest.approx(np.exp(-0.5), rel=1e-6)  # L = 0 with C = -1
    # the speck does not disturb the patch: the same W as the patch alone (catches a speck's
    # unusable piece being used as a plane or spreading through the filling of pivots)
    alone = np.full((64, 64), np.nan, np.float32)
    alone[40:60, 40:60] = dem[40:60, 40:60]
    expected = spline_obscurance(alone, SplineParams(8, 8, -1.0, 0.5))
    np.testing.assert_array_equal(w[40:60, 40:60], expected[40:60, 40:60])


def test_float_dtypes_agree(terrain):
    params = SplineParams(16, 16, -0.2, 0.3)
    w32 = spline_obscurance(terrain, params)
    w64 = spline_obscurance(terrain.astype(np.float64), params)
    np.testing.assert_array_equal(w32, w64)


def test_bad_params():
    with pytest.raises(ValueError):
        SplineParams(1, 4, 0, 1)
    with pytest.raises(ValueError):
        SplineParams(4, 4, 0, -1)
    with pytest.raises(ValueError):
        spline_obscurance(np.zeros(5), SplineParams(2, 2, 0, 1))


@pytest.mark.parametrize("piece", [(8, 8), (7, 11), (2, 3), (32, 32)])
def test_numba_kernels_agree_with_numpy_reference(terrain, piece):
    dem = terrain.copy()
    dem[40:52, 60:90] = np.nan
    dem[100:103, :] = np.nan
    params = SplineParams(piece[0], piece[1], -0.5, 0.3)
    fast = spline_obscurance(dem, params, lattice_origin=(3, 5), engine="numba")
    slow = spline_obscurance(dem, params, lattice_origin=(3, 5), engine="numpy")
    assert np.array_equal(np.isnan(fast), np.isnan(slow))
    np.testing.assert_allclose(fast, slow, atol=1e-5, rtol=0)


@pytest.mark.parametrize("engine", ["numba", "numpy"])
def test_crop_equals_whole_cropped(terrain, engine):
    params = SplineParams(9, 9, -0.3, 0.2)
    whole = spline_obscurance(terrain, params, engine=engine)
    crop = (slice(17, 150), slice(40, 41))
    assert np.array_equal(spline_obscurance(terrain, params, crop=crop, engine=engine), whole[crop])


def test_unknown_engine():
    with pytest.raises(ValueError, match="engine"):
        spline_obscurance(np.zeros((4, 4)), SplineParams(2, 2, 0, 1), engine="gpu")
