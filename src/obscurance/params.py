"""Resolving the user's parameters (text with units) into a method in pixels and z units.

Defaults (documented in the README):

* piece size: 32 pixels' worth of ground, square on the ground (for a geographic DEM the
  ground size of a pixel is taken at the raster's centre latitude, see :mod:`obscurance.units`);
  clamped to the raster for tiny rasters;
* offset C: 0 (a plane gives W = 1 exactly, as true obscurance does);
* decay k: ``DEFAULT_DECAY_PIECES / piece size on the ground`` per metre, i.e. a depth of one
  fortieth of a piece below Ψ gives W = 1/e.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .errors import ParameterError
from .io import DemInfo
from .methods import Method, SplineMethod, SplineParams
from .units import (METRES_PER_UNIT, GroundCell, ground_cell, length_to_unit, normalise_unit,
                    parse_length, parse_rate, rate_to_unit, vertical_unit_from_crs)

DEFAULT_PIECE_PX = 32
DEFAULT_DECAY_PIECES = 40.0
DEFAULT_OFFSET_M = 0.0

VERTICAL_UNITS = ("m", "cm", "km", "ft", "us-ft")
PIECE_UNITS = ("px", "m", "km", "ft", "us-ft", "deg")
METHODS = ("spline",)


@dataclass(frozen=True)
class MethodOptions:
    """A method's parameters as the user wrote them (None = default).

    Attributes
    ----------
    method : str
        ``spline``.
    piece_size : str, optional
        e.g. ``32px``, ``500m``, ``1600ft``, ``0.01deg``; a bare number is pixels.
    offset : str, optional
        C, e.g. ``-2m``; a bare number is in the DEM's vertical unit.
    decay : str, optional
        k, e.g. ``0.05/m``; a bare number is per DEM vertical unit.
    z_unit : str, optional
        ``m``, ``ft`` or ``us-ft``: overrides the vertical unit the file declares.
    """

    method: str = "spline"
    piece_size: str | None = None
    offset: str | None = None
    decay: str | None = None
    z_unit: str | None = None


@dataclass(frozen=True)
class Resolution:
    """A method resolved for one raster, with what a run report and metadata should say."""

    method: Method
    z_unit: str
    z_unit_source: str
    cell: GroundCell
    report: list[str] = field(default_factory=list)

    def metadata(self) -> dict[str, str]:
        """Tags for the output: the method's plus units."""
        tags = dict(self.method.metadata())
        tags["OBSCURANCE_Z_UNIT"] = self.z_unit
        return tags


def resolve_z_unit(info: DemInfo, override: str | None) -> tuple[str, str]:
    """The DEM's vertical unit and where it came from.

    Order: ``--z-unit``; the band's unit metadata; a compound CRS's vertical axis; metres.
    """
    if override:
        unit = normalise_unit(override)
        if unit not in VERTICAL_UNITS:
            raise ParameterError(f"unknown vertical unit {override!r}; use m, ft or us-ft")
        return unit, "--z-unit"
    if info.z_unit_from_file:
        unit = normalise_unit(info.z_unit_from_file)
        if unit in VERTICAL_UNITS:
            return unit, f"the band's unit metadata ({info.z_unit_from_file!r})"
    unit = vertical_unit_from_crs(info.crs_wkt)
    if unit:
        return unit, "the CRS's vertical axis"
    if info.z_unit_from_file:
        return "m", (f"assumed: the band's unit {info.z_unit_from_file!r} is not one we know; "
                     "set --z-unit")
    return "m", "assumed: the file does not say; set --z-unit if not metres"


def _piece_pixels(text: str | None, cell: GroundCell, info: DemInfo) -> tuple[int, int]:
    if text is None:
        ground = DEFAULT_PIECE_PX * math.sqrt(cell.dx_m * cell.dy_m)
        nx = max(2, round(ground / cell.dx_m))
        ny = max(2, round(ground / cell.dy_m))
        return min(nx, max(info.width, 2)), min(ny, max(info.height, 2))
    q = parse_length(text, PIECE_UNITS)
    if q.value <= 0:
        raise ParameterError(f"--piece-size {text}: must be positive")
    if q.unit in (None, "px"):
        nx = ny = round(q.value)
    elif q.unit == "deg":
        if not cell.geographic:
            raise ParameterError(f"--piece-size {text}: degrees need a geographic CRS; "
                                 "give the size in m or ft")
        nx, ny = round(q.value / cell.dx_native), round(q.value / cell.dy_native)
    else:
        metres = q.value * METRES_PER_UNIT[q.unit]
        nx, ny = round(metres / cell.dx_m), round(metres / cell.dy_m)
    if nx < 2 or ny < 2:
        raise ParameterError(f"--piece-size {text}: is {nx} x {ny} px here; "
                             "pieces need at least 2 px on each side")
    if nx > info.width and ny > info.height:
        raise ParameterError(f"--piece-size {text}: {nx} x {ny} px is larger than the "
                             f"raster ({info.width} x {info.height} px)")
    return nx, ny


def _fmt(value: float) -> str:
    return f"{value:.4g}"


def resolve(options: MethodOptions, info: DemInfo) -> Resolution:
    """Resolve ``options`` for the DEM ``info`` describes.

    Raises
    ------
    ParameterError
        Unknown method or unit, unreadable numbers, sizes out of range.
    """
    if options.method not in METHODS:
        raise ParameterError(f"unknown method {options.method!r}; use one of {', '.join(METHODS)}")
    z_unit, z_source = resolve_z_unit(info, options.z_unit)
    cell = ground_cell(info.crs_wkt, info.transform, info.width, info.height)
    nx, ny = _piece_pixels(options.piece_size, cell, info)
    piece_m = math.sqrt(nx * cell.dx_m * ny * cell.dy_m)
    z_m = METRES_PER_UNIT[z_unit]

    if options.offset is None:
        offset = DEFAULT_OFFSET_M / z_m
    else:
        q = parse_length(options.offset, VERTICAL_UNITS)
        offset = q.value if q.unit is None else length_to_unit(q, z_unit)
    if options.decay is None:
        decay = DEFAULT_DECAY_PIECES / piece_m * z_m
    else:
        q = parse_rate(options.decay, VERTICAL_UNITS)
        decay = q.value if q.unit is None else rate_to_unit(q, z_unit)
        if decay < 0:
            raise ParameterError(f"--decay {options.decay}: must not be negative")

    params = SplineParams(piece_x=nx, piece_y=ny, offset=offset, decay=decay)
    method = SplineMethod(params=params)
    where = f" at latitude {cell.latitude:.4f}" if cell.geographic else ""
    report = [
        f"ground pixel: {_fmt(cell.dx_m)} m x {_fmt(cell.dy_m)} m{where}",
        f"vertical unit: {z_unit} ({z_source})",
        f"method: spline; piece {nx} x {ny} px = {_fmt(nx * cell.dx_m)} m x "
        f"{_fmt(ny * cell.dy_m)} m",
        f"offset C = {_fmt(offset * z_m)} m = {_fmt(offset)} {z_unit}",
        f"decay k = {_fmt(decay / z_m)} /m = {_fmt(decay)} /{z_unit}",
    ]
    return Resolution(method=method, z_unit=z_unit, z_unit_source=z_source, cell=cell,
                      report=report)
