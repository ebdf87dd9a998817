"""What resolving any method shares: the ground scale S in pixels, the decay rate, the
raster's reach, and the report's figures."""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError
from ..io.reading import DemInfo
from ..units import (HORIZONTAL_UNITS, GroundCell, ground_length, ground_rows, parse_rate,
                     rate_to_unit)

__all__ = ["DEFAULT_PIECE_PX", "PIECE_UNITS", "VERTICAL_UNITS", "fmt", "metres_and_unit",
           "parse_decay", "piece_pixels", "raster_reach_m"]

#: The ground scale S: 32 pixels' worth of ground.
DEFAULT_PIECE_PX = 32
VERTICAL_UNITS = ("m", "cm", "km", "ft", "us-ft")
PIECE_UNITS = HORIZONTAL_UNITS


def piece_pixels(text: str | None, cell: GroundCell, info: DemInfo) -> tuple[int, int]:
    """``--piece-size`` in pixels (x, y); default the ground scale S, clamped to the raster.

    Raises
    ------
    ParameterError
        Unreadable, under 2 px on a side, or larger than the raster.
    """
    if text is None:
        ground = DEFAULT_PIECE_PX * math.sqrt(cell.dx_m * cell.dy_m)
        nx = max(2, round(ground / cell.dx_m))
        ny = max(2, round(ground / cell.dy_m))
        return min(nx, max(info.width, 2)), min(ny, max(info.height, 2))
    length = ground_length(text, "--piece-size", cell)
    nx, ny = round(length.px_x), round(length.px_y)
    if nx < 2 or ny < 2:
        raise ParameterError(f"--piece-size {text}: is {nx} x {ny} px here; "
                             "pieces need at least 2 px on each side")
    if nx > info.width and ny > info.height:
        raise ParameterError(f"--piece-size {text}: {nx} x {ny} px is larger than the "
                             f"raster ({info.width} x {info.height} px)")
    return nx, ny


def fmt(value: float) -> str:
    """A figure of the report: four significant digits."""
    return f"{value:.4g}"


def metres_and_unit(label: str, value_m: float, value_unit: float, unit: str,
                    per: bool = False) -> str:
    """``label = <value> m = <value> <unit>`` for the report; once when the unit is metres."""
    slash = "/" if per else ""
    text = f"{label} = {fmt(value_m)} {slash}m"
    return text if unit == "m" else f"{text} = {fmt(value_unit)} {slash}{unit}"


def parse_decay(text: str, z_unit: str) -> float:
    """``--decay`` in per-z-unit (a bare number already is).

    Raises
    ------
    ParameterError
    """
    q = parse_rate(text, VERTICAL_UNITS)
    decay = q.value if q.unit is None else rate_to_unit(q, z_unit)
    if decay < 0:
        raise ParameterError(f"--decay {text}: must not be negative")
    return decay


def raster_reach_m(info: DemInfo, cell: GroundCell) -> float:
    """The raster's diagonal on the ground plus one pixel, in metres: no two pixels are further
    apart, so a radius or shadow length beyond it gives what this one gives.

    For a geographic CRS the widest row's pixel width is taken (the row nearest the equator).
    """
    rows = ground_rows(info.crs_wkt, info.transform, cell)
    dx_max = float(np.max(rows.dx_at(np.array([-0.5, 0.0, max(info.height - 1, 0),
                                                info.height - 0.5]))))
    dx_max = max(dx_max, cell.dx_m)
    return math.hypot(info.width * dx_max, info.height * cell.dy_m) + max(dx_max, cell.dy_m)
