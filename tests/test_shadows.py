"""Cast shadows by sweeps (obscurance.methods.relief.cast_shadows) against independent
references: the continuous shadow outline of analytic shapes, the brute-force ray march,
and the sweep's own windows (tiled == untiled); and the fused relief pass against numpy."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
import rasterio
from rasterio.windows import Window

from obscurance.methods.relief import (Light, ReliefMethod, ReliefParams, cast_shadows,
                                       cast_shadows_march, horn_gradient, lambert,
                                       relief_shading)
from obscurance.units import GroundRows

from conftest import SHARED_DEMS, fractal_terrain

AZIMUTHS = (0.0, 45.0, 90.0, 315.0)
N = 121
BOX = (49.5, 69.5, 44.5, 74.5, 30.0)  # rows, columns (pixel edges) and height of the box


def box_height(r, c):
    r0, r1, c0, c1, h = BOX
    return np.where((r >= r0) & (r <= r1) & (c >= c0) & (c <= c1), h, 0.0)


def cone_height(r, c):
    return np.maximum(0.0, 40.0 - np.hypot(r - N // 2, c - N // 2))


def grid(shape_fn):
    rr, cc = np.mgrid[0:N, 0:N].astype(np.float64)
    return shape_fn(rr, cc)


def continuous_lit(shape_fn, light, length=400.0, step=0.02):
    """The exact outline: march the continuous shape (not the grid) in tiny steps.

    A ray is followed only while it can still be blocked: it is lit so far, below the
    shape's highest point, and not past the box around the shape's support (where the shape
    is 0) in the direction it moves; the rest stay as they are.
    """
    rr, cc = np.mgrid[0:N, 0:N].astype(np.float64)
    z0 = shape_fn(rr, cc)
    az, tan_alt = math.radians(light.azimuth), math.tan(math.radians(light.altitude))
    dr, dc = -math.cos(az), math.sin(az)  # towards the light, pixels per pixel of ground
    lit = np.ones((N, N), bool)
    zmax = float(z0.max())
    rows, cols = np.nonzero(z0 > 0)  # the support, a pixel wider (the shapes' edges)
    lo_r, hi_r, lo_c, hi_c = rows.min() - 1, rows.max() + 1, cols.min() - 1, cols.max() + 1
    flat, r0, c0, z = lit.ravel(), rr.ravel(), cc.ravel(), z0.ravel()
    ray = np.arange(N * N)
    for d in np.arange(step, length, step):
        r, c, h = r0[ray] + d * dr, c0[ray] + d * dc, z[ray] + d * tan_alt
        done = ((h > zmax) | ((r < lo_r) & (dr <= 0)) | ((r > hi_r) & (dr >= 0))
                | ((c < lo_c) & (dc <= 0)) | ((c > hi_c) & (dc >= 0)))
        if done.any():
            ray, r, c, h = ray[~done], r[~done], c[~done], h[~done]
            if ray.size == 0:
                break
        hit = shape_fn(r, c) > h + 1e-9
        flat[ray[hit]] = False
        ray = ray[~hit]
    return lit


def lit_facing(z, light, dx=1.0):
    de, dn = horn_gradient(z, np.full(z.shape[0], dx), dx)
    return lambert(de, dn, light) > 0


@pytest.mark.parametrize("shape_fn", [box_height, cone_height], ids=["box", "cone"])
@pytest.mark.parametrize("azimuth", AZIMUTHS)
@pytest.mark.parametrize("altitude", [10.0, 30.0, 60.0])
def test_analytic_shapes_match_outline_and_march(shape_fn, azimuth, altitude):
    z = grid(shape_fn)
    light = Light(azimuth, altitude)
    dx = np.ones(N)
    sweep = cast_shadows(z, dx, 1.0, light, 400.0)
    march = cast_shadows_march(z, dx, 1.0, light, 400.0)
    exact = continuous_lit(shape_fn, light)
    mask = lit_facing(z, light)
    assert (~exact[mask]).sum() > 0 or altitude == 60.0  # there is a shadow to find
    assert np.mean(sweep[mask] == exact[mask]) >= 0.97
    assert np.mean(sweep[mask] == march[mask]) >= 0.97
    # the shadow's length: H / tan(altitude) behind the top (box) or apex (cone)
    if shape_fn is box_height and azimuth in (0.0, 90.0):
        length = BOX[4] / math.tan(math.radians(altitude))
        if azimuth == 0.0:  # light from the north: shadow south of the box, column 60
            shadowed = np.flatnonzero(~sweep[70:, 60])
            assert shadowed.size == pytest.approx(min(length, N - 70), abs=1.5)
        else:  # from the east: shadow west of it, row 60
            shadowed = np.flatnonzero(~sweep[60, :45])
            assert shadowed.size == pytest.approx(min(length, 45), abs=1.5)


@pytest.mark.parametrize("azimuth", [17.0, 200.0, 123.0, 260.0])
def test_any_azimuth_agrees_with_outline(azimuth):
    for shape_fn in (box_height, cone_height):
        z = grid(shape_fn)
        light = Light(azimuth, 20.0)
        sweep = cast_shadows(z, np.ones(N), 1.0, light, 400.0)
        exact = continuous_lit(shape_fn, light)
        mask = lit_facing(z, light)
        assert np.mean(sweep[mask] == exact[mask]) >= 0.97


def test_shadow_edges_are_not_striped():
    """A long straight wall lit at a skew azimuth: the shadow's far edge is a straight line
    (each row's shadow length varies by at most one pixel from the next row's)."""
    z = np.zeros((80, 200))
    z[:, 150] = 20.0
    sweep = cast_shadows(z, np.ones(80), 1.0, Light(100.0, 15.0), 500.0)
    lengths = np.array([np.count_nonzero(~sweep[r, :150]) for r in range(5, 60)])
    expected = 20.0 / math.tan(math.radians(15.0)) * math.sin(math.radians(100.0))
    assert np.abs(lengths - expected).max() <= 1.5
    assert np.abs(np.diff(lengths)).max() <= 1


def test_length_limit_and_nodata():
    z = np.full((40, 60), 100.0)
    z[:, 30] = 150.0
    light = Light(270.0, 30.0)  # shadow 86.6 m = 8.7 px long with 10 m pixels
    lit = cast_shadows(z, np.full(40, 10.0), 10.0, light, 1000.0)
    assert lit[:, :31].all() and not lit[:, 31:39].any() and lit[:, 39:].all()
    short = cast_shadows(z, np.full(40, 10.0), 10.0, light, 30.0)
    assert not short[:, 31:34].any() and short[:, 34:].all()
    z[:, 30] = np.nan  # a nodata wall casts nothing; nodata pixels are lit
    assert cast_shadows(z, np.full(40, 10.0), 10.0, light, 1000.0).all()


def _read(name, window=None):
    with rasterio.open(SHARED_DEMS / name) as src:
        z = src.read(1, window=window).astype(np.float64)
        nodata = src.nodata
    if nodata is not None:
        z[z == nodata] = np.nan
    return z


@pytest.mark.skipif(not SHARED_DEMS.exists(), reason="shared DEMs not available")
@pytest.mark.parametrize("name, cell, dy, z_to_m, window", [
    ("slo_ptuj_lidar1m_1000.tif", 1.0, 1.0, 1.0, Window(300, 200, 260, 240)),
    ("sf_south_usgs24k_ft_converted.tif", 30.0, 30.0, 0.3048, None),
    ("N44W072.hgt", 66.0, 92.6, 1.0, Window(400, 500, 250, 230)),  # 3 arc-seconds at 44.4 N
])
def test_real_dems_agree_with_the_march(name, cell, dy, z_to_m, window):
    z = _read(name, window) * z_to_m
    dx = np.full(z.shape[0], cell)
    for azimuth in AZIMUTHS:
        for altitude in (10.0, 25.0):
            light = Light(azimuth, altitude)
            length = 150 * cell
            sweep = cast_shadows(z, dx, dy, light, length)
            march = cast_shadows_march(z, dx, dy, light, length)
            de, dn = horn_gradient(z, dx, dy)
            mask = (lambert(de, dn, light) > 0) & np.isfinite(z)
            assert (~march[mask]).sum() > 20  # shadows are there
            assert np.mean(sweep[mask] == march[mask]) >= 0.97, (azimuth, altitude)


@pytest.mark.parametrize("azimuth", [0.0, 33.0, 90.0, 135.0, 222.0, 315.0])
def test_windows_equal_the_whole(azimuth):
    rows, cols = 97, 131
    z = fractal_terrain(rows, cols, seed=3, relief=60.0).astype(np.float64)
    z[40:45, 60:70] = np.nan
    dx = np.full(rows, 2.0)
    light, length = Light(azimuth, 12.0), 40.0
    origin = (1000, -37)  # global position of z[0, 0]
    whole = cast_shadows(z, dx, 2.0, light, length, origin=origin, dx_ref_m=2.0)
    halo = int(math.ceil(length / 2.0)) + 2
    tiled = np.zeros_like(whole)
    for r0 in range(0, rows, 29):
        for c0 in range(0, cols, 37):
            r1, c1 = min(rows, r0 + 29), min(cols, c0 + 37)
            R0, C0 = max(0, r0 - halo), max(0, c0 - halo)
            R1, C1 = min(rows, r1 + halo), min(cols, c1 + halo)
            crop = (slice(r0 - R0, r1 - R0), slice(c0 - C0, c1 - C0))
            tiled[r0:r1, c0:c1] = cast_shadows(z[R0:R1, C0:C1], dx[R0:R1], 2.0, light, length,
                                               crop=crop, origin=(origin[0] + R0,
                                                                  origin[1] + C0),
                                               dx_ref_m=2.0)
    assert np.array_equal(tiled, whole)
    assert not whole.all()


@dataclass(frozen=True)
class FixedW:
    """A stand-in W method: W = 0.7 everywhere valid."""

    name: str = "fixed"
    bytes_per_pixel: float = 8.0

    def halo(self):
        return 1, 1

    def lattice(self):
        return 1, 1

    def compute(self, dem, valid, window, lattice_origin, crop=None):
        w = np.where(valid, np.float32(0.7), np.float32(np.nan))
        return w if crop is None else w[crop]


@pytest.mark.parametrize("multi, shadows", [(False, False), (False, True), (True, True)])
def test_fused_relief_equals_the_numpy_formulas(multi, shadows):
    z = fractal_terrain(60, 70, seed=5, relief=300.0).astype(np.float64)
    valid = np.ones(z.shape, bool)
    valid[10:14, 20:25] = False
    params = ReliefParams(lights=(Light(300.0, 25.0), Light(45.0, 60.0, 0.5)),
                          multidirectional=multi, shadows=shadows, shadow_length_m=2000.0,
                          ambient=0.4, diffuse=0.6, z_to_m=1.0)
    method = ReliefMethod(inner=FixedW(), params=params, rows=GroundRows(10.0, 10.0),
                          dx_m_min=10.0)
    crop = (slice(3, 55), slice(5, 61))
    got = method.compute(z.astype(np.float32), valid, Window(0, 0, 70, 60), (0, 0), crop)
    dem = np.where(valid, z.astype(np.float32).astype(np.float64), np.nan)
    ref = relief_shading(np.where(valid, 0.7, np.nan).astype(np.float32), dem,
                         np.full(60, 10.0), 10.0, params)[crop]
    assert got.shape == ref.shape
    np.testing.assert_allclose(got, ref, atol=1e-6, equal_nan=True)
    assert np.array_equal(np.isnan(got), ~valid[crop])
