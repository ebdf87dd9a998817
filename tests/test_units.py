"""Lengths, rates, vertical units and ground pixel sizes."""

from __future__ import annotations

import math

import pytest
from rasterio.crs import CRS
from rasterio.transform import from_origin

from obscurance.errors import ParameterError
from obscurance.units import (Quantity, ground_cell, length_to_unit, normalise_unit,
                              parse_length, parse_rate, rate_to_unit, vertical_unit_from_crs)

ALL = ("px", "m", "km", "ft", "us-ft", "deg")


@pytest.mark.parametrize("text,expected", [
    ("32px", Quantity(32, "px")), ("500m", Quantity(500, "m")), ("1600ft", Quantity(1600, "ft")),
    ("0.01deg", Quantity(0.01, "deg")), ("32", Quantity(32, None)), ("-2m", Quantity(-2, "m")),
    (" 1.5 km ", Quantity(1.5, "km")), ("10us-ft", Quantity(10, "us-ft")), ("1e3m", Quantity(1000, "m")),
])
def test_parse_length(text, expected):
    assert parse_length(text, ALL) == expected


@pytest.mark.parametrize("text", ["", "m", "12 parsecs", "abc", "5 m m", "--2m"])
def test_parse_length_rejects(text):
    with pytest.raises(ParameterError):
        parse_length(text, ALL)


def test_parse_length_unit_not_allowed_here():
    with pytest.raises(ParameterError, match="unknown unit"):
        parse_length("3px", ("m", "ft"))


@pytest.mark.parametrize("text,expected", [
    ("0.05/m", Quantity(0.05, "m")), ("0.015/ft", Quantity(0.015, "ft")),
    ("0.2", Quantity(0.2, None)), ("2 / km", Quantity(2, "km")), ("0.1 per m", Quantity(0.1, "m")),
])
def test_parse_rate(text, expected):
    assert parse_rate(text, ("m", "km", "ft", "us-ft")) == expected


@pytest.mark.parametrize("text", ["0.05/", "/m", "x/m", "0.05/furlong"])
def test_parse_rate_rejects(text):
    with pytest.raises(ParameterError):
        parse_rate(text, ("m", "ft"))


def test_conversions_are_consistent():
    assert length_to_unit(Quantity(1, "m"), "ft") == pytest.approx(1 / 0.3048)
    assert rate_to_unit(Quantity(1, "m"), "ft") == pytest.approx(0.3048)
    # k*L is the same whichever unit: L = 10 m = 32.8 ft.
    assert 10 * rate_to_unit(Quantity(0.05, "m"), "m") == pytest.approx(
        length_to_unit(Quantity(10, "m"), "ft") * rate_to_unit(Quantity(0.05, "m"), "ft"))
    assert length_to_unit(Quantity(3937, "us-ft"), "m") == pytest.approx(1200)


@pytest.mark.parametrize("name,unit", [("metre", "m"), ("Meters", "m"), ("foot", "ft"),
                                       ("US survey foot", "us-ft"), ("ftUS", "us-ft"),
                                       ("furlong", None)])
def test_normalise_unit(name, unit):
    assert normalise_unit(name) == unit


def test_ground_cell_projected_metres_and_feet():
    # near the central meridian (scale 0.9996: within the tolerance of 1e-3, nominal size)
    cell = ground_cell(CRS.from_epsg(32633).to_wkt(), from_origin(500000, 5200000, 10, 20), 10, 10)
    assert (cell.dx_m, cell.dy_m, cell.geographic) == (10, 20, False)
    feet = ground_cell(CRS.from_epsg(2227).to_wkt(), from_origin(6561666, 2100000, 100, 100),
                       10, 10)  # between its standard parallels
    assert feet.native_unit == "us-ft"
    assert feet.dx_m == pytest.approx(100 * 1200 / 3937)


def test_ground_cell_geographic_uses_centre_latitude():
    step = 1 / 1200
    t = from_origin(-72.0, 45.0, step, step)
    cell = ground_cell(CRS.from_epsg(4326).to_wkt(), t, 1200, 1200)
    assert cell.geographic and cell.latitude == pytest.approx(44.5)
    # WGS84 at 44.5 N: 1 deg of longitude ~ 79.5 km, of latitude ~ 111.1 km.
    assert cell.dx_m == pytest.approx(79_560 * step, rel=2e-3)
    assert cell.dy_m == pytest.approx(111_100 * step, rel=2e-3)
    assert cell.dx_m == pytest.approx(cell.dy_m * math.cos(math.radians(44.5)), rel=5e-3)


def test_vertical_unit_from_compound_crs():
    compound = CRS.from_string("EPSG:2227+6360")  # NAD83 / California 3 (ftUS) + NAVD88 height (ftUS)
    assert vertical_unit_from_crs(compound.to_wkt()) == "us-ft"
    assert vertical_unit_from_crs(CRS.from_epsg(32633).to_wkt()) is None
