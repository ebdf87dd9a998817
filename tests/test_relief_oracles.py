"""Small, fast oracles of the relief's compiled kernels (cast shadows, the fused direct light):
the selection the mutation tester runs against ``methods/_relief_kernels.py`` with
``NUMBA_DISABLE_JIT=1`` (docs/testing.md, "Mutation testing"), as tests/test_kernel_oracles.py
for the other kernels. Nothing here compares the code with itself but the crops, which are
checked against the whole raster that the continuous box checks:

* cast shadows of a box against the ray-box intersection of the continuous box, for azimuths
  in every octant, cut at the shadow length, on unequal pixels, for a window far from the
  raster's origin; a cone's against the continuous cone's clearance under the ray;
* the fused relief kernel on planes against the geometry's Lambert cosines.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from obscurance.methods.relief import Light, cast_shadows


# ----------------------------------------------------------------------------- cast shadows
BOX_N = 32
BOX = (13, 18, 12, 17, 6.0)  # rows r0..r1, columns c0..c1 (inclusive), height


def _box_dem() -> np.ndarray:
    r0, r1, c0, c1, h = BOX
    z = np.zeros((BOX_N, BOX_N))
    z[r0:r1 + 1, c0:c1 + 1] = h
    return z


def _box_oracle(light: Light, max_len: float) -> tuple[np.ndarray, np.ndarray]:
    """(lit, decided): a ground pixel (z = 0) is in shadow when its ray towards the light
    meets the continuous box [r0 - 1/2, r1 + 1/2] x [c0 - 1/2, c1 + 1/2] (the bilinear
    faces ramp over the pixel beside it) at a horizontal distance t below the ray's reach,
    min(H / tan(altitude), max_len). A pixel is *decided* when the answer stays the same with
    the box 1.5 px larger or smaller and the reach 1.5 px longer or shorter, and the pixel is
    not on the box or beside it."""
    r0, r1, c0, c1, h = BOX
    az, alt = math.radians(light.azimuth), math.radians(light.altitude)
    de, dn = math.sin(az), math.cos(az)  # towards the light: east = +col, north = -row
    reach = min(h / math.tan(alt), max_len)
    t = np.linspace(0.0, reach + 2.0, int((reach + 2.0) * 40) + 1)
    r, c = np.mgrid[0:BOX_N, 0:BOX_N].astype(float)
    rr = r[..., None] - t * dn
    cc = c[..., None] + t * de

    def blocked(margin: float, limit: float) -> np.ndarray:
        inside = ((rr >= r0 - 0.5 - margin) & (rr <= r1 + 0.5 + margin)
                  & (cc >= c0 - 0.5 - margin) & (cc <= c1 + 0.5 + margin))
        return np.any(inside & (t < limit), axis=-1)

    lit = ~blocked(0.0, reach)
    variants = [blocked(m, reach + d) for m in (-1.5, 1.5) for d in (-1.5, 1.5)]
    decided = np.all([v == variants[0] for v in variants], axis=0)
    decided &= ~((r >= r0 - 2) & (r <= r1 + 2) & (c >= c0 - 2) & (c <= c1 + 2))
    return lit, decided


@pytest.mark.parametrize("azimuth", [0.0, 37.0, 90.0, 151.0, 200.0, 243.0, 270.0, 322.0])
def test_box_shadow_matches_the_continuous_box(azimuth):
    """Every octant of the light's azimuth (both sweep orientations, both directions);
    altitude 25 degrees: the shadow reaches H / tan(25) = 12.9 px."""
    light = Light(azimuth, 25.0)
    lit, decided = _box_oracle(light, 100.0)
    assert (~lit & decided).sum() >= 20  # a shadow to find
    for origin in ((0, 0), (203, 117)):  # a window far from the raster's origin too
        got = cast_shadows(_box_dem(), np.ones(BOX_N), 1.0, light, 100.0, origin=origin)
        np.testing.assert_array_equal(got[decided], lit[decided], err_msg=f"{origin}")


@pytest.mark.parametrize("azimuth", [90.0, 200.0])
def test_box_shadow_is_cut_at_the_shadow_length(azimuth):
    """Only terrain within the shadow length (ground distance) blocks the light."""
    light = Light(azimuth, 12.0)  # reach 28 px: cut at 9 px
    lit, decided = _box_oracle(light, 9.0)
    got = cast_shadows(_box_dem(), np.ones(BOX_N), 1.0, light, 9.0)
    assert (~lit & decided).sum() >= 10
    np.testing.assert_array_equal(got[decided], lit[decided])


@pytest.mark.parametrize("azimuth", [0.0, 90.0, 180.0, 270.0, 37.0, 200.0])
def test_box_shadow_of_crops_is_the_whole_rasters(azimuth):
    """Crops that start and end inside the shadow (the window's own rows and columns as its
    first and last): the shadow of each crop is the whole raster's there, which
    test_box_shadow_matches_the_continuous_box checks."""
    light = Light(azimuth, 25.0)
    z = _box_dem()
    whole = cast_shadows(z, np.ones(BOX_N), 1.0, light, 100.0)
    for rows, cols in [((3, 30), (2, 29)), ((15, 21), (3, 30)), ((2, 31), (14, 20)),
                       ((20, 27), (20, 27)), ((5, 12), (5, 12))]:
        crop = (slice(*rows), slice(*cols))
        got = cast_shadows(z, np.ones(BOX_N), 1.0, light, 100.0, crop=crop)
        np.testing.assert_array_equal(got, whole[crop], err_msg=f"{crop}")
        # the same crop of a window that starts at global (2, 1): lines anchored globally
        window = cast_shadows(z[2:, 1:], np.ones(BOX_N - 2), 1.0, light, 100.0,
                              crop=(slice(rows[0] - 2, rows[1] - 2), slice(cols[0] - 1, cols[1] - 1)),
                              origin=(2, 1))
        np.testing.assert_array_equal(window, whole[crop], err_msg=f"window {crop}")


def test_box_shadow_on_unequal_pixels():
    """Pixels 2 m wide and 1 m high: the ground distance, not the pixel count, decides."""
    light = Light(90.0, 45.0)  # from the east: the shadow falls west, 6 m: 3 px of 2 m
    z = _box_dem()
    got = cast_shadows(z, np.full(BOX_N, 2.0), 1.0, light, 100.0)
    r0, r1, c0, c1, _ = BOX
    rows = slice(r0 + 1, r1)
    assert got[rows, c0 - 4].all() and got[rows, c0 - 5].all() and not got[rows, c0 - 2].any()


def _cone(r, c):
    """A cone 9 m high, slope 1, apex at (15.3, 16.6): smooth terrain, unlike the box, where
    the sweep's interpolation along its lines decides."""
    return np.maximum(0.0, 9.0 - np.hypot(r - 15.3, c - 16.6))


@pytest.mark.parametrize("azimuth", [23.0, 90.0, 141.0, 200.0, 296.0])
def test_cone_shadow_matches_the_continuous_cone(azimuth):
    """Each ground pixel's clearance under the light's ray (the lowest height of the ray above
    the continuous cone along it, sampled every 1/40 px): pixels clearly below (< -0.35 m)
    are in shadow, clearly above (> 0.35 m) lit; pixels on the cone itself are left out."""
    light = Light(azimuth, 30.0)
    az, alt = math.radians(azimuth), math.radians(30.0)
    n = 32
    r, c = np.mgrid[0:n, 0:n].astype(float)
    z = _cone(r, c)
    t = np.linspace(0.0, 30.0, 1201)[1:]
    rr = r[..., None] - t * math.cos(az)
    cc = c[..., None] + t * math.sin(az)
    clearance = np.min(z[..., None] + t * math.tan(alt) - _cone(rr, cc), axis=-1)
    ground = z == 0.0
    got = cast_shadows(z, np.ones(n), 1.0, light, 100.0)
    shadow, lit = ground & (clearance < -0.35), ground & (clearance > 0.35)
    assert shadow.sum() >= 15
    assert not got[shadow].any() and got[lit].all()


# -------------------------------------------------------------------- the fused direct light
def _lambert(gx: float, gy: float, azimuth: float, altitude: float) -> float:
    """cos of the angle between a plane's normal (-dz/dE, -dz/dN, 1) and the direction to a
    light at (azimuth, altitude): the geometry, not Horn's formula."""
    az, alt = math.radians(azimuth), math.radians(altitude)
    light = np.array([math.cos(alt) * math.sin(az), math.cos(alt) * math.cos(az), math.sin(alt)])
    normal = np.array([-gx, -gy, 1.0]) / math.sqrt(1.0 + gx * gx + gy * gy)
    return float(np.dot(normal, light))


def test_relief_kernel_on_planes():
    """On a plane (Horn's gradient is exact there; pixels 2 m x 3 m) the
    fused kernel is clip(diffuse sum_k I_k max(cos_k, 0) [lit_k] + ambient W, 0, 1), with
    three lights, one of them blocked on half the raster."""
    from obscurance.methods._relief_kernels import relief_kernel

    rows, cols = 9, 11
    dx = np.full(rows, 2.0)  # east-west metres per row
    dy = 3.0
    gx, gy = 0.4, -0.7  # dz/dE, dz/dN
    east = np.cumsum(np.ones((rows, cols)), axis=1) * dx[:, None]
    north = -np.arange(rows, dtype=float)[:, None] * dy * np.ones((1, cols))
    z = gx * east + gy * north
    lights = [(315.0, 45.0, 1.0), (100.0, 20.0, 0.6), (200.0, 60.0, 0.3)]
    az = np.radians([x[0] for x in lights])
    alt = np.radians([x[1] for x in lights])
    intensity = np.array([x[2] for x in lights])
    lit = np.ones((3, rows, cols), np.bool_)
    lit[1, :, 5:] = False  # the second light blocked on the east half
    w = np.random.default_rng(5).uniform(0.4, 1.0, (rows, cols))  # each pixel's own W
    out = np.empty((rows, cols), np.float32)
    relief_kernel(z, dx, dy, 0, rows, 0, cols, np.sin(az), np.cos(az), np.sin(alt),
                  np.cos(alt), intensity, np.empty(0), lit, True, w, 0.3, 0.5, out,
                  np.ones((3, 0, 0)), False, np.ones((0, 0)), False)
    for r in range(1, rows - 1):
        for c in range(1, cols - 1):
            direct = sum(i * max(_lambert(gx, gy, a, h), 0.0)
                         for k, (a, h, i) in enumerate(lights) if lit[k, r, c])
            assert out[r, c] == pytest.approx(min(max(0.5 * direct + 0.3 * w[r, c], 0.0), 1.0),
                                              abs=1e-6), (r, c)
