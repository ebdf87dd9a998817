"""Ground pixel sizes and lengths against closed forms of the ellipsoid (not pyproj, which
the package uses): a geographic pixel is N(phi) cos(phi) dlon wide and M(phi) dphi high,
with the WGS 84 radii of curvature N = a / sqrt(1 - e^2 sin^2 phi) and
M = a (1 - e^2) / (1 - e^2 sin^2 phi)^(3/2); lengths follow the options' documented rule (a
bare number is pixels of sqrt(dx dy), a ground length is divided by each axis's size)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from affine import Affine
from rasterio.crs import CRS

from obscurance.units import ground_cell, ground_length, ground_rows, length_to_unit, parse_length

A = 6378137.0
F = 1.0 / 298.257223563
E2 = F * (2.0 - F)
WGS84 = CRS.from_epsg(4326).to_wkt()


def parallel_m(lat_deg: float, dlon_deg: float) -> float:
    phi = math.radians(lat_deg)
    return A / math.sqrt(1.0 - E2 * math.sin(phi) ** 2) * math.cos(phi) * math.radians(dlon_deg)


def meridian_m(lat_deg: float, dlat_deg: float) -> float:
    phi = math.radians(lat_deg)
    return A * (1.0 - E2) / (1.0 - E2 * math.sin(phi) ** 2) ** 1.5 * math.radians(dlat_deg)


@pytest.mark.parametrize("top, rows", [(45.0, 3600), (-10.0, 1200), (71.0, 600)])
def test_geographic_cell_is_the_ellipsoids_at_the_centre_latitude(top, rows):
    """Pixels of 2" x 1" (unequal), the reference latitude at the raster's centre."""
    dx, dy = 2.0 / 3600, 1.0 / 3600
    cell = ground_cell(WGS84, Affine(dx, 0, 10.0, 0, -dy, top), 1000, rows)
    centre = top - dy * rows / 2.0
    assert cell.geographic and cell.latitude == pytest.approx(centre, abs=1e-12)
    assert cell.dx_m == pytest.approx(parallel_m(centre, dx), rel=1e-7)
    assert cell.dy_m == pytest.approx(meridian_m(centre, dy), rel=1e-6)
    assert (cell.dx_native, cell.dy_native) == (dx, dy)


def test_geographic_rows_narrow_towards_the_pole():
    """Each row's width is the parallel's arc through the row's centre."""
    dx, dy, top = 3.0 / 3600, 3.0 / 3600, 60.0
    transform = Affine(dx, 0, 0.0, 0, -dy, top)
    cell = ground_cell(WGS84, transform, 1201, 1201)
    rows = ground_rows(WGS84, transform, cell)
    r = np.array([0.0, 600.0, 1200.0, -5000.0])
    expected = [parallel_m(top - dy / 2.0 - dy * k, dx) for k in r]
    np.testing.assert_allclose(rows.dx_at(r), expected, rtol=1e-9)
    assert rows.dy_m == pytest.approx(meridian_m(top - dy * 1201 / 2.0, dy), rel=1e-6)


def test_projected_cell_in_us_feet_with_unequal_axes():
    crs = CRS.from_epsg(2227).to_wkt()  # NAD83 / California zone 3 (ftUS)
    cell = ground_cell(crs, Affine(30.0, 0, 6e6, 0, -20.0, 2e6), 100, 100)
    assert cell.dx_m == pytest.approx(30.0 * 1200.0 / 3937.0, rel=1e-12)
    assert cell.dy_m == pytest.approx(20.0 * 1200.0 / 3937.0, rel=1e-12)
    assert not cell.geographic


def test_lengths_follow_the_documented_rule():
    cell = ground_cell(WGS84, Affine(2.0 / 3600, 0, 10.0, 0, -1.0 / 3600, 45.5), 100, 3600)
    g = ground_length("2km", "--radius", cell)
    assert (g.px_x, g.px_y, g.metres, g.in_pixels) == pytest.approx(
        (2000.0 / cell.dx_m, 2000.0 / cell.dy_m, 2000.0, False))
    g = ground_length("150cm", "--radius", cell)
    assert g.metres == pytest.approx(1.5)
    g = ground_length("10", "--radius", cell)
    assert (g.px_x, g.px_y, g.in_pixels) == (10.0, 10.0, True)
    assert g.metres == pytest.approx(10.0 * math.sqrt(cell.dx_m * cell.dy_m))
    g = ground_length("0.01deg", "--radius", cell)
    assert (g.px_x, g.px_y) == pytest.approx((0.01 * 1800, 0.01 * 3600))
    assert g.metres == pytest.approx(0.01 * 3600 * cell.dy_m)
    assert length_to_unit(parse_length("3km", ("m", "km")), "m") == pytest.approx(3000.0)
    assert length_to_unit(parse_length("250cm", ("m", "cm")), "m") == pytest.approx(2.5)


# ------------------------------------------------------------------ projections' scale
def test_web_mercator_pixels_are_the_ellipsoids_arcs():
    """EPSG:3857 maps (lon, lat) of the ellipsoid with the sphere's formulas, x = a lon,
    y = a ln tan(pi/4 + lat/2): a map pixel dx wide is dx N cos(phi) / a of ground east-west
    and dy M cos(phi) / a north-south (M, N the ellipsoid's radii), per row east-west.

    PROJ's factors for EPSG:3857 are the sphere's (sec phi both ways), which puts the ground
    pixel 0.17 % short east-west and 0.15 % long north-south at
    46 degrees: the tolerances allow for that, and still catch a scale applied wrongly."""
    crs = CRS.from_epsg(3857).to_wkt()
    size, rows, cols = 14.0, 400, 300
    top = A * math.log(math.tan(math.pi / 4 + math.radians(46.0) / 2))
    transform = Affine(size, 0, 1.2e6, 0, -size, top)
    cell = ground_cell(crs, transform, cols, rows)

    def lat_of(y: float) -> float:
        return math.degrees(2.0 * math.atan(math.exp(y / A)) - math.pi / 2)

    centre = lat_of(top - size * rows / 2.0)
    phi = math.radians(centre)
    w = 1.0 - E2 * math.sin(phi) ** 2
    assert cell.dx_m == pytest.approx(size * math.cos(phi) / math.sqrt(w), rel=2.5e-3)
    assert cell.dy_m == pytest.approx(size * math.cos(phi) * (1.0 - E2) / w ** 1.5, rel=2.5e-3)
    # per row: the ratio to the centre row's, where the sphere's and the ellipsoid's agree
    rows_m = ground_rows(crs, transform, cell).dx_at(np.array([0.0, 100.0, 399.0]))
    for r, got in zip((0.0, 100.0, 399.0), rows_m):
        p = math.radians(lat_of(top - size * (r + 0.5)))
        assert got / cell.dx_m == pytest.approx(math.cos(p) / math.cos(phi), rel=1e-6)


@pytest.mark.parametrize("west_km, east_km, scaled", [(-300.0, 290.0, False),
                                                      (-420.0, -150.0, True),
                                                      (-100.0, 420.0, True)])
def test_utm_scale_far_from_the_central_meridian(west_km, east_km, scaled):
    """UTM's scale k0 (1 + x^2 / (2 k0^2 R^2)) at x from the central meridian (the sphere's
    Transverse Mercator; the ellipsoid's differs by < 2e-5 here): within 1e-3 of 1 up to
    about 330 km, where the nominal pixel is the ground's; a raster reaching beyond on either
    side has its ground pixel the map pixel over the scale at its centre."""
    crs = CRS.from_epsg(32633).to_wkt()
    size = 30.0
    cols = int(round((east_km - west_km) * 1000.0 / size))
    transform = Affine(size, 0, 500000.0 + west_km * 1000.0, 0, -size, 5.0e6)
    cell = ground_cell(crs, transform, cols, 200)
    if not scaled:
        assert (cell.dx_m, cell.dy_m) == (size, size)
        return
    x = (west_km + east_km) / 2.0 * 1000.0
    k0, radius = 0.9996, 6371000.0
    k = k0 * (1.0 + x * x / (2.0 * k0 * k0 * radius * radius))
    assert cell.scales is not None
    assert cell.dx_m == pytest.approx(size / k, rel=3e-5)
    assert cell.dy_m == pytest.approx(size / k, rel=3e-5)


@pytest.mark.parametrize("text", ["0", "0m", "-2km", "0deg"])
def test_lengths_must_be_positive(text):
    from obscurance.errors import ParameterError

    cell = ground_cell(WGS84, Affine(1.0 / 3600, 0, 10.0, 0, -1.0 / 3600, 45.5), 100, 100)
    with pytest.raises(ParameterError, match="must be positive"):
        ground_length(text, "--radius", cell)
