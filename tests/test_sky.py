"""Sky light S (issue 23): closed forms, an independent quadrature on real DEMs, windows."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rasterio
from rasterio.windows import Window
from scipy import integrate
from scipy.ndimage import gaussian_filter

from conftest import SHARED_DEMS, fractal_terrain
from sky_reference import radiance, reference_sky

from obscurance.methods.sky import (MODELS, sky_halo_px, sky_illumination, sky_tables,
                                    sun_disc_fraction)


def _sky(z, dx=1.0, dy=1.0, z_to_m=1.0, radius=40.0, directions=32, model="uniform",
         sun=(315.0, 45.0), **kw):
    z = np.asarray(z, float)
    return sky_illumination(z, np.ones(z.shape, bool), np.full(z.shape[0], dx), dy, z_to_m,
                            radius, directions, (model,), sun, **kw)[0]


@pytest.mark.parametrize("model", MODELS)
def test_a_flat_open_plain_is_one(model):
    s = _sky(np.full((40, 50), 7.0), model=model, sun=(120.0, 20.0))
    assert np.all(s == np.float32(1.0))


@pytest.mark.parametrize("slope_deg, azimuth_deg", [(10, 0), (30, 90), (45, 200), (60, 33)])
def test_a_tilted_open_plane_under_a_uniform_sky(slope_deg, azimuth_deg):
    """(1 + cos a) / 2; the exact march with many directions converges to it."""
    n = 90
    y, x = np.mgrid[0:n, 0:n].astype(float)
    t = math.tan(math.radians(slope_deg))
    az = math.radians(azimuth_deg)
    z = t * (x * math.sin(az) - y * math.cos(az))  # rises towards azimuth_deg
    s = _sky(z, radius=30.0, directions=256, algorithm="exact")
    expected = (1.0 + math.cos(math.radians(slope_deg))) / 2.0
    assert abs(s[45, 45] - expected) < 2e-4
    # the default far field and 32 directions (the 32 sectors alone: up to 6e-4 at 60 deg)
    assert abs(_sky(z, radius=30.0)[45, 45] - expected) < 1.5e-3


def test_a_point_on_a_trench_floor_between_tall_walls():
    """Walls of height H whose tops are w either side of a long north-south trench: the
    horizon in azimuth phi has tangent (H / w) |sin phi|, so S = 1 / sqrt(1 + (H / w)^2)
    (uniform sky). The floor is columns c - 20 .. c + 20, the walls' first pixels (their
    tops, the bilinear terrain ramping up to them) are 21 px from c."""
    rows, cols, w = 801, 161, 21
    z = np.zeros((rows, cols))
    c, r = cols // 2, rows // 2
    for ratio in (0.5, 1.0, 3.0):
        z[:, :c - w + 1] = z[:, c + w:] = ratio * w
        s = _sky(z, radius=1000.0, directions=512, algorithm="exact",
                 crop=(slice(r, r + 1), slice(c, c + 1)))
        want = 1.0 / math.sqrt(1.0 + ratio ** 2)
        # the exact march's whole-pixel steps miss the walls' tops by a little
        assert abs(s[0, 0] - want) < 3e-3
        # the far field's windows centred on the ray: a wall up to half a window beside the
        # ray counts as on it (raises the horizon), and a far sample a window's step past
        # the wall's top reads a pixel behind it (lowers it) (docs/sky.md)
        fast = _sky(z, radius=1000.0, directions=64, crop=(slice(r, r + 1), slice(c, c + 1)))
        assert abs(fast[0, 0] - want) < 0.015


def test_tables_normalisations():
    """The flat plain's irradiance: pi (uniform), 7 pi / 9 for L = (1 + 2 sin e) / 3, and the
    clear sky's against scipy's quadrature of its radiance."""
    assert sky_tables("uniform", 32)[:, 0, 0].sum() == pytest.approx(math.pi, rel=1e-12)
    assert sky_tables("overcast", 7)[:, 0, 0].sum() == pytest.approx(7 * math.pi / 9, rel=1e-12)
    for sun in ((315.0, 45.0), (100.0, 10.0), (0.0, 80.0)):
        want, _ = integrate.dblquad(
            lambda e, p: radiance("clear", p, e, sun) * math.sin(e) * math.cos(e),
            0.0, 2 * math.pi, 1e-9, math.pi / 2, epsabs=1e-10)
        norm = radiance("clear", 0.0, math.pi / 2, sun) * 0 + want
        for nd in (16, 33):
            assert sky_tables("clear", nd, sun)[:, 0, 0].sum() == pytest.approx(norm, rel=1e-4)


def test_clear_sky_sector_tables_match_the_uniform_closed_form():
    """The clear sky's quadrature, applied to the overcast radiance, gives the closed forms."""
    from obscurance.methods import sky as sky_module

    original = sky_module.sky_radiance

    def overcast_as_clear(model, azimuth, elevation, sun=(0, 0)):
        return original("overcast", azimuth, elevation, sun)

    sky_module.sky_radiance = overcast_as_clear
    try:
        numeric = sky_tables("clear", 12)
    finally:
        sky_module.sky_radiance = original
    closed = sky_tables("overcast", 12)
    assert np.allclose(numeric[:, :, 0], closed[:, :, 0], atol=1e-9)
    # the sector's sin/cos integrals from 22 sub-azimuths (midpoint rule) against the exact
    assert np.allclose(numeric[:, :, 1:], closed[:, :, 1:], atol=2e-4)


def test_sun_facing_slopes_exceed_one_under_a_clear_sky():
    n = 60
    y, x = np.mgrid[0:n, 0:n].astype(float)
    z = -0.5 * x  # falls to the east, faces the morning sun
    s = _sky(z, model="clear", sun=(90.0, 25.0), radius=20.0)
    away = _sky(-z, model="clear", sun=(90.0, 25.0), radius=20.0)
    assert s[30, 30] > 1.05 and away[30, 30] < 0.8


def test_windows_agree_bit_for_bit_and_inputs_are_unmodified():
    z = fractal_terrain(157, 131, seed=3).astype(np.float64)
    z_before = z.copy()
    valid = np.ones(z.shape, bool)
    valid[40:47, 60:70] = False
    dx = np.linspace(9.0, 9.5, z.shape[0])
    radius = 300.0
    whole = sky_illumination(z, valid, dx, 10.0, 1.0, radius, 16, ("clear", "overcast"),
                             (200.0, 30.0), threads=2)
    hx, hy = sky_halo_px(radius, float(dx.min()), 10.0)
    for r0, c0, h, w in [(0, 0, 50, 61), (53, 37, 41, 29), (100, 90, 57, 41)]:
        rr0, cc0 = max(0, r0 - hy), max(0, c0 - hx)
        rr1, cc1 = min(z.shape[0], r0 + h + hy), min(z.shape[1], c0 + w + hx)
        part = sky_illumination(z[rr0:rr1, cc0:cc1], valid[rr0:rr1, cc0:cc1], dx[rr0:rr1],
                                10.0, 1.0, radius, 16, ("clear", "overcast"), (200.0, 30.0),
                                crop=(slice(r0 - rr0, r0 - rr0 + h), slice(c0 - cc0, c0 - cc0 + w)),
                                origin=(rr0, cc0), threads=1)
        assert np.array_equal(part, whole[:, r0:r0 + h, c0:c0 + w], equal_nan=True)
    assert np.array_equal(z, z_before)
    assert np.isnan(whole[:, 42, 65]).all() and np.isfinite(whole[:, 10, 10]).all()


def _dem(name, window):
    with rasterio.open(SHARED_DEMS / name) as src:
        z = src.read(1, window=window).astype(np.float64)
        nodata = src.nodata
    valid = np.isfinite(z) if nodata is None else (z != nodata)
    return z, valid


_DEMS = [
    ("slo_ptuj_lidar1m_1000.tif", 1.0, 1.0, 1.0, Window(350, 250, 260, 240)),
    ("sf_south_usgs24k_ft_converted.tif", 30.0, 30.0, 0.3048, Window(60, 80, 220, 260)),
    ("N44W072.hgt", 66.3, 92.6, 1.0, Window(500, 400, 230, 250)),
    (None, 10.0, 10.0, 1.0, None),  # a synthetic 10 m DEM
]


@pytest.mark.parametrize("name, dx, dy, z_to_m, window", _DEMS)
def test_against_an_independent_quadrature(name, dx, dy, z_to_m, window):
    """The issue's accuracy: r >= 0.99 and mean |dS| <= 0.01 for the three skies (32
    directions, 64 px radius; the reference: 180 azimuths x 180 elevations, half-pixel
    bilinear steps)."""
    if name is None:
        # 10 m DEMs are smooth at the pixel scale (interpolated from contours or lidar)
        z = gaussian_filter(fractal_terrain(220, 230, seed=7).astype(np.float64), 2.0)
        z = (z - z.min()) / (z.max() - z.min()) * 300.0
        valid = np.ones(z.shape, bool)
    else:
        if not SHARED_DEMS.exists():
            pytest.skip("shared DEMs not available")
        z, valid = _dem(name, window)
    radius = 64 * math.sqrt(dx * dy)
    m = int(math.ceil(radius / min(dx, dy))) + 2
    pixels = [(r, c) for r in range(m, z.shape[0] - m, 9) for c in range(m, z.shape[1] - m, 9)
              if valid[r - 1:r + 2, c - 1:c + 2].all()]
    assert len(pixels) > 80
    for model in MODELS:
        sun = (315.0, 30.0)
        ref = reference_sky(z * z_to_m, dx, dy, pixels, radius, model, sun, 180, 180)
        s = sky_illumination(z, valid, np.full(z.shape[0], dx), dy, z_to_m, radius, 32,
                             (model,), sun)[0]
        got = np.array([s[r, c] for r, c in pixels])
        assert np.mean(np.abs(got - ref)) <= 0.01, model
        assert np.corrcoef(got, ref)[0, 1] >= 0.99, model


def test_sun_disc_fraction_closed_forms():
    alt, size = 20.0, 4.0
    t = np.tan(np.radians([alt - 5, alt - 2.5, alt, alt + 2.5, alt + 5, 0.0]))
    t[-1] = -np.inf
    f = sun_disc_fraction(t, alt, size)
    assert f[0] == 1.0 and f[1] == 1.0 and abs(f[2] - 0.5) < 1e-6 and f[3] == 0.0
    assert f[4] == 0.0 and f[5] == 1.0
    # a chord one radius / 2 below the centre: 1 - (acos(.5) - .5 sqrt(.75)) / pi
    half = sun_disc_fraction(np.tan(np.radians([alt - 1.0])), alt, size)[0]
    assert abs(half - (1 - (math.acos(0.5) - 0.5 * math.sqrt(0.75)) / math.pi)) < 1e-6
