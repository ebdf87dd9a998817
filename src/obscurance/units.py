"""Parsing lengths and rates with units, and the ground size of a raster's pixels.

Lengths are written like ``32px``, ``500m``, ``1.5km``, ``1600ft``, ``1600us-ft``, ``0.01deg``;
rates (the decay k) like ``0.05/m`` or ``0.015/ft``. A bare number keeps the unit the caller
says is the default (pixels for horizontal sizes, the DEM's vertical unit for C and k).

Ground pixel size
-----------------
* Projected CRS: the pixel size times the CRS's linear unit (metre, foot, US survey foot).
* Geographic CRS: ground distances come from :class:`pyproj.Geod` on the CRS's own ellipsoid.
  A pixel's east-west width shrinks with latitude, so the size is taken at a *reference
  latitude*: the latitude of the raster's centre (for ``run``). Its north-south height is the
  geodesic length of one pixel step along the meridian at that latitude.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace

import numpy as np

from .errors import ParameterError
from .projscale import ProjectionScales, projection_scales

#: Metres per unit, for the vertical and horizontal units we accept.
METRES_PER_UNIT: dict[str, float] = {
    "m": 1.0,
    "cm": 0.01,
    "km": 1000.0,
    "ft": 0.3048,
    "us-ft": 1200.0 / 3937.0,
}

_UNIT_ALIASES: dict[str, str] = {
    "m": "m", "metre": "m", "metres": "m", "meter": "m", "meters": "m",
    "cm": "cm", "km": "km",
    "ft": "ft", "foot": "ft", "feet": "ft", "intl-ft": "ft", "international foot": "ft",
    "us-ft": "us-ft", "usft": "us-ft", "ftus": "us-ft", "us_ft": "us-ft",
    "us survey foot": "us-ft", "us-foot": "us-ft", "foot_us": "us-ft", "us foot": "us-ft",
    "px": "px", "pixel": "px", "pixels": "px",
    "deg": "deg", "degree": "deg", "degrees": "deg", "°": "deg",
}

#: The units every horizontal length option takes (``deg`` on a geographic CRS only). A bare
#: number is pixels, for every horizontal length option (see :func:`ground_length`).
HORIZONTAL_UNITS = ("px", "m", "cm", "km", "ft", "us-ft", "deg")

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_LENGTH_RE = re.compile(rf"^\s*({_NUMBER})\s*([A-Za-z_\- °]*?)\s*$")
_RATE_RE = re.compile(rf"^\s*({_NUMBER})\s*(?:(?:/|per\s+)\s*([A-Za-z_\- ]+?))?\s*$")


def normalise_unit(name: str) -> str | None:
    """Return the canonical unit name for ``name`` (``m``, ``ft``, ``us-ft``, ``px``, ...).

    Parameters
    ----------
    name : str
        A unit as a user or a file's metadata spells it ("metre", "US survey foot", "ft").

    Returns
    -------
    str or None
        The canonical name, or None when the unit is not known.
    """
    return _UNIT_ALIASES.get(name.strip().lower())


@dataclass(frozen=True)
class Quantity:
    """A number with a canonical unit (``None`` when the user gave a bare number)."""

    value: float
    unit: str | None

    def __str__(self) -> str:
        return f"{self.value:g}{self.unit or ''}"


def parse_length(text: str, allowed: tuple[str, ...]) -> Quantity:
    """Parse a length such as ``500m`` or ``32px``.

    Parameters
    ----------
    text : str
        The user's text.
    allowed : tuple of str
        Canonical units accepted here (e.g. ``("px", "m", "ft", "us-ft", "deg")``).

    Returns
    -------
    Quantity
        With ``unit=None`` for a bare number.

    Raises
    ------
    ParameterError
        When the text is not a number with one of the allowed units.
    """
    return _parse(_LENGTH_RE, text, allowed, "a length (try e.g. 500m, 32px, 1600ft)")


def parse_rate(text: str, allowed: tuple[str, ...]) -> Quantity:
    """Parse a rate per length such as ``0.05/m`` (the unit is the denominator).

    Parameters
    ----------
    text : str
        The user's text.
    allowed : tuple of str
        Canonical length units accepted as the denominator.

    Returns
    -------
    Quantity
        ``value`` per ``unit``; ``unit=None`` for a bare number.

    Raises
    ------
    ParameterError
        When the text is not a rate with one of the allowed units.
    """
    return _parse(_RATE_RE, text, allowed, "a rate (try e.g. 0.05/m or 0.015/ft)")


def _parse(pattern: re.Pattern, text: str, allowed: tuple[str, ...], what: str) -> Quantity:
    """A number and an optional unit (``pattern``'s two groups), checked against ``allowed``."""
    match = pattern.match(str(text))
    if not match:
        raise ParameterError(f"cannot read {text!r} as {what}")
    value = float(match.group(1))
    if not math.isfinite(value):
        raise ParameterError(f"{text!r} is not a finite number")
    unit_text = match.group(2)
    if not unit_text:
        return Quantity(value, None)
    unit = normalise_unit(unit_text)
    if unit is None or unit not in allowed:
        raise ParameterError(
            f"unknown unit {unit_text!r} in {text!r}; use one of: {', '.join(allowed)}")
    return Quantity(value, unit)


def length_to_unit(q: Quantity, target: str) -> float:
    """Convert a vertical length in metric/imperial units to ``target`` units."""
    assert q.unit is not None
    return q.value * METRES_PER_UNIT[q.unit] / METRES_PER_UNIT[target]


def rate_to_unit(q: Quantity, target: str) -> float:
    """Convert a rate per ``q.unit`` to a rate per ``target`` unit."""
    assert q.unit is not None
    return q.value * METRES_PER_UNIT[target] / METRES_PER_UNIT[q.unit]


@dataclass(frozen=True)
class GroundCell:
    """The ground size of one pixel.

    Attributes
    ----------
    dx_m, dy_m : float
        East-west and north-south size in metres (at ``latitude`` for geographic CRSs).
    dx_native, dy_native : float
        The same in the CRS's own unit (``native_unit``): metres, feet or degrees.
    native_unit : str
        ``m``, ``ft``, ``us-ft``, another linear unit name, or ``deg``.
    geographic : bool
        Whether the CRS is geographic.
    latitude : float or None
        The reference latitude used for geographic CRSs.
    scales : ProjectionScales or None
        A projected CRS's scale factors where they are not 1 (``dx_m`` and ``dy_m`` are then
        ground sizes at the raster's centre; see :mod:`obscurance.projscale`).
    """

    dx_m: float
    dy_m: float
    dx_native: float
    dy_native: float
    native_unit: str
    geographic: bool
    latitude: float | None = None
    scales: ProjectionScales | None = None


def ground_cell(crs_wkt: str, transform, width: int, height: int,
                latitude: float | None = None) -> GroundCell:
    """Ground size of a pixel of a north-up raster.

    Parameters
    ----------
    crs_wkt : str
        The raster's CRS as WKT.
    transform : affine.Affine
        Its geotransform (not rotated).
    width, height : int
        Raster size, used to find the centre latitude of a geographic raster.
    latitude : float, optional
        Reference latitude (degrees) to use instead of the raster centre's.

    Returns
    -------
    GroundCell
    """
    dx, dy = abs(transform.a), abs(transform.e)
    projected = _plain_projected_unit(crs_wkt)
    if projected is not None:  # GDAL (loaded already) knows; pyproj is imported only here
        return _scaled(_projected_cell(dx, dy, *projected), crs_wkt, transform, width, height)
    from pyproj import CRS

    crs = CRS.from_wkt(crs_wkt)
    horizontal = crs.sub_crs_list[0] if crs.is_compound else crs
    if horizontal.is_geographic:
        geod = horizontal.get_geod()
        if geod is None:  # pragma: no cover - every geographic CRS has an ellipsoid
            raise ParameterError("the geographic CRS has no ellipsoid")
        if latitude is None:
            latitude = transform.f + transform.e * height / 2.0
        latitude = max(-89.999, min(89.999, float(latitude)))
        lat_lo = max(-90.0, latitude - dy / 2.0)
        lat_hi = min(90.0, latitude + dy / 2.0)
        _, _, dy_m = geod.inv(0.0, lat_lo, 0.0, lat_hi)
        dy_m *= dy / (lat_hi - lat_lo)
        _, _, dx_m = geod.inv(-dx / 2.0, latitude, dx / 2.0, latitude)
        return GroundCell(dx_m, dy_m, dx, dy, "deg", True, latitude)
    axis = horizontal.axis_info[0]
    return _scaled(_projected_cell(dx, dy, axis.unit_name, axis.unit_conversion_factor),
                   crs_wkt, transform, width, height)


def _scaled(cell: GroundCell, crs_wkt: str, transform, width: int, height: int) -> GroundCell:
    """``cell`` of a projected raster with its ground size divided by the projection's scale
    where that is not 1 (:func:`~obscurance.projscale.projection_scales`)."""
    scales = projection_scales(crs_wkt, transform, width, height)
    if scales is None:
        return cell
    return replace(cell, dx_m=cell.dx_m / scales.parallel, dy_m=cell.dy_m / scales.meridional,
                   scales=scales)


def _projected_cell(dx: float, dy: float, unit_name: str | None, factor: float | None
                    ) -> GroundCell:
    """The :class:`GroundCell` of a projected CRS whose axes are in ``unit_name``, ``factor``
    metres each."""
    factor = factor or 1.0
    unit = normalise_unit(unit_name or "") or unit_name or "m"
    if unit in METRES_PER_UNIT and math.isclose(METRES_PER_UNIT[unit], factor, rel_tol=1e-6):
        factor = METRES_PER_UNIT[unit]
    return GroundCell(dx * factor, dy * factor, dx, dy, unit, False, None)


#: Words only the WKT (1 or 2) of a CRS with a vertical part contains.
_VERTICAL_WKT = re.compile(r"VERT|COMPD|COMPOUND", re.IGNORECASE)


def _plain_projected_unit(crs_wkt: str) -> tuple[str, float] | None:
    """(unit name, metres per unit) of a projected CRS with no vertical part, from GDAL's
    reading of the WKT (rasterio is loaded anyway; importing pyproj costs about 0.1-0.2 s of
    start-up); None for any other CRS (pyproj reads those)."""
    if not crs_wkt or _VERTICAL_WKT.search(crs_wkt):
        return None
    from rasterio.crs import CRS
    from rasterio.errors import CRSError

    try:
        crs = CRS.from_wkt(crs_wkt)
        if not crs.is_projected or crs.is_geographic:
            return None
        name, factor = crs.linear_units_factor
    except (CRSError, ValueError):
        return None
    return name, float(factor)


def vertical_unit_from_crs(crs_wkt: str) -> str | None:
    """The vertical unit of a compound CRS's vertical axis, or None when there is none."""
    if crs_wkt and not _VERTICAL_WKT.search(crs_wkt):
        return None  # no vertical part (and pyproj need not be imported)
    from pyproj import CRS

    crs = CRS.from_wkt(crs_wkt)
    candidates = []
    if crs.is_compound:
        candidates = [c for c in crs.sub_crs_list if c.is_vertical]
    elif crs.is_vertical:
        candidates = [crs]
    for vertical in candidates:
        for axis in vertical.axis_info:
            unit = normalise_unit(axis.unit_name or "")
            if unit in METRES_PER_UNIT:
                return unit
            factor = axis.unit_conversion_factor
            for name, metres in METRES_PER_UNIT.items():
                if factor and math.isclose(factor, metres, rel_tol=1e-6):
                    return name
    return None


@dataclass(frozen=True)
class GroundLength:
    """A horizontal length option resolved for one raster.

    Attributes
    ----------
    px_x, px_y : float
        The length in pixels along a row and along a column.
    metres : float
        On the ground (for a length in pixels: that many pixels of the geometric mean size
        ``sqrt(dx dy)``).
    in_pixels : bool
        Whether the user gave it in pixels (or as a bare number).
    """

    px_x: float
    px_y: float
    metres: float
    in_pixels: bool


def ground_length(text: str, option: str, cell: GroundCell) -> GroundLength:
    """Resolve a horizontal length option (``--piece-size``, ``--radius``, ``--shadow-length``)
    by the one rule they share: a bare number is pixels; ``m``, ``cm``, ``km``, ``ft``,
    ``us-ft`` are ground lengths; ``deg`` are degrees of a geographic CRS (of latitude for a
    ground length, of longitude along a row).

    Raises
    ------
    ParameterError
        Unreadable text, an unknown unit, a length that is not positive, degrees on a
        projected CRS.
    """
    q = parse_length(text, HORIZONTAL_UNITS)
    if not q.value > 0:
        raise ParameterError(f"{option} {text}: must be positive")
    if q.unit in (None, "px"):
        return GroundLength(q.value, q.value, q.value * math.sqrt(cell.dx_m * cell.dy_m), True)
    if q.unit == "deg":
        if not cell.geographic:
            raise ParameterError(f"{option} {text}: degrees need a geographic CRS; give the "
                                 "length in px, m or ft")
        return GroundLength(q.value / cell.dx_native, q.value / cell.dy_native,
                            q.value * cell.dy_m / cell.dy_native, False)
    metres = q.value * METRES_PER_UNIT[q.unit]
    return GroundLength(metres / cell.dx_m, metres / cell.dy_m, metres, False)


@dataclass(frozen=True)
class GroundRows:
    """Per-row ground pixel size: a geographic raster's pixels narrow towards the poles.

    Attributes
    ----------
    dx_m, dy_m : float
        The pixel size in metres (at the reference latitude for geographic CRSs).
    geographic : bool
    lat0 : float
        Latitude (degrees) of the centre of row 0 (geographic only).
    dlat : float
        Latitude step per row in degrees (negative for north-up rasters).
    dlon_rad : float
        Pixel width in radians of longitude.
    semi_major, e2 : float
        The ellipsoid's semi-major axis (m) and squared eccentricity.
    scales : ProjectionScales or None
        A projected CRS's scale factors (per-row east-west size ``map_dx_m / h(row)``).
    map_dx_m : float
        The nominal (map) pixel width in metres, with ``scales``.
    """

    dx_m: float
    dy_m: float
    geographic: bool = False
    lat0: float = 0.0
    dlat: float = 0.0
    dlon_rad: float = 0.0
    semi_major: float = 0.0
    e2: float = 0.0
    scales: ProjectionScales | None = field(default=None, compare=False)
    map_dx_m: float = 0.0

    def dx_at(self, rows: np.ndarray) -> np.ndarray:
        """East-west size in metres of the pixels of raster rows ``rows`` (may be outside it).

        For a geographic CRS this is the length of the pixel's arc of the parallel through
        the row's centre, ``N(phi) cos(phi) dlon``; otherwise the constant ``dx_m``.
        """
        rows = np.asarray(rows, dtype=np.float64)
        if self.scales is not None:
            return self.map_dx_m / self.scales.parallel_at(rows)
        if not self.geographic:
            return np.full(rows.shape, self.dx_m)
        phi = np.radians(np.clip(self.lat0 + self.dlat * rows, -89.999, 89.999))
        n = self.semi_major / np.sqrt(1.0 - self.e2 * np.sin(phi) ** 2)
        return n * np.cos(phi) * self.dlon_rad


def ground_rows(crs_wkt: str, transform, cell: GroundCell) -> GroundRows:
    """The :class:`GroundRows` of a north-up raster whose reference cell is ``cell``."""
    if cell.scales is not None:
        return GroundRows(cell.dx_m, cell.dy_m, scales=cell.scales,
                          map_dx_m=cell.dx_m * cell.scales.parallel)
    if not cell.geographic:
        return GroundRows(cell.dx_m, cell.dy_m)
    from pyproj import CRS

    crs = CRS.from_wkt(crs_wkt)
    horizontal = crs.sub_crs_list[0] if crs.is_compound else crs
    ellipsoid = horizontal.ellipsoid
    assert ellipsoid is not None  # a geographic CRS has its ellipsoid
    a = float(ellipsoid.semi_major_metre)
    b = float(ellipsoid.semi_minor_metre)
    return GroundRows(cell.dx_m, cell.dy_m, True, lat0=transform.f + transform.e / 2.0,
                      dlat=transform.e, dlon_rad=math.radians(abs(transform.a)),
                      semi_major=a, e2=1.0 - (b / a) ** 2)
