"""Resolving the user's parameters (text with units) into a method in pixels and z units.

Defaults (documented in the README) derive from one ground scale S: 32 pixels' worth of
ground, square on the ground (for a geographic DEM the ground size of a pixel is taken at the
raster's centre latitude, see :mod:`obscurance.units`), clamped to the raster for tiny rasters.
Each method resolves its own options (:mod:`obscurance.resolvers`: ``multiscale``, the default,
``spline``, ``horizon``); :func:`resolve` finds the method by name, refuses the options it does
not take, and fixes the vertical unit and the piece in pixels. Relief shading (direct light) is
resolved here too (:func:`resolve_relief`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .errors import ParameterError
from .io.reading import DemInfo
from .methods import Method
from .optiontable import check_method_options
from .projscale import scale_report
from .methods.height_limits import stated_height_limits
from .methods.relief import Light, ReliefMethod, ReliefParams
from .resolvers import DEFAULT_METHOD, MethodOptions, MethodScale, method_entry, method_names
from .resolvers.common import (DEFAULT_PIECE_PX, PIECE_UNITS, VERTICAL_UNITS, fmt, piece_pixels,
                               raster_reach_m)
from .resolvers.horizon import (DEFAULT_DIRECTIONS, DEFAULT_HORIZON_DECAY_PIECES,
                                DEFAULT_RADIUS_PIECES)
from .resolvers.spline import (SPLINE_DECAY_PIECES, SPLINE_OFFSET_PER_PIECE,
                               SPLINE_PIECE_PER_SCALE)
from .units import (METRES_PER_UNIT, GroundCell, ground_cell, ground_length, ground_rows,
                    normalise_unit, vertical_unit_from_crs)

__all__ = ["DEFAULT_DIRECTIONS", "DEFAULT_HORIZON_DECAY_PIECES", "DEFAULT_METHOD",
           "DEFAULT_PIECE_PX", "DEFAULT_RADIUS_PIECES", "METHODS", "PIECE_UNITS",
           "SPLINE_DECAY_PIECES", "SPLINE_OFFSET_PER_PIECE", "SPLINE_PIECE_PER_SCALE",
           "VERTICAL_UNITS", "MethodOptions", "ReliefOptions", "Resolution", "parse_light",
           "raster_reach_m", "resolve", "resolve_relief", "resolve_z_unit"]

#: The registered methods' names (the ``--method`` choices).
METHODS = method_names()


@dataclass(frozen=True)
class Resolution:
    """A method resolved for one raster, with what a run report and metadata should say.

    Attributes
    ----------
    method : Method
    z_unit : str
        The DEM's vertical unit (``m``, ``ft`` ...).
    z_unit_source : str
        Where ``z_unit`` came from (``--z-unit``, the band's unit metadata ...), for the report.
    cell : GroundCell
        The ground size of a pixel.
    details : tuple of str
        The method's own report lines (and relief's), after the units.
    """

    method: Method
    z_unit: str
    z_unit_source: str
    cell: GroundCell
    details: tuple[str, ...] = ()
    z_factor: float | None = None

    @property
    def report(self) -> list[str]:
        """The report's lines, built from the fields: the ground pixel, the vertical unit and
        where it came from, then :attr:`details`."""
        cell = self.cell
        where = f" at latitude {cell.latitude:.4f}" if cell.geographic else ""
        scaled = [] if cell.scales is None else [scale_report(cell.scales)]
        return [f"ground pixel: {fmt(cell.dx_m)} m x {fmt(cell.dy_m)} m{where}", *scaled,
                f"vertical unit: {self.z_unit} ({self.z_unit_source})", *self.details]

    def metadata(self) -> dict[str, str]:
        """Tags for the output: the method's plus units."""
        tags = dict(self.method.metadata())
        tags["OBSCURANCE_Z_UNIT"] = self.z_unit
        if self.z_factor is not None and self.z_factor != 1.0:
            tags["OBSCURANCE_Z_FACTOR"] = f"{self.z_factor:.10g}"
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


def resolve(options: MethodOptions, info: DemInfo) -> Resolution:
    """Resolve ``options`` for the DEM ``info`` describes (the method's own resolver, see
    :mod:`obscurance.resolvers`).

    Raises
    ------
    ParameterError
        Unknown method or unit, an option the method does not take, unreadable numbers,
        sizes out of range.
    """
    entry = method_entry(options.method)
    check_method_options(options)
    if options.z_factor is not None and not (math.isfinite(options.z_factor)
                                             and options.z_factor > 0):
        raise ParameterError(f"--z-factor {options.z_factor:g}: must be a positive number")
    z_unit, z_source = resolve_z_unit(info, options.z_unit)
    cell = ground_cell(info.crs_wkt, info.transform, info.width, info.height)
    nx, ny = piece_pixels(options.piece_size, cell, info)
    if options.piece_size is None and entry.piece_per_scale != 1.0:
        nx = max(2, round(nx * entry.piece_per_scale))
        ny = max(2, round(ny * entry.piece_per_scale))
    method, lines = entry.resolve(options, MethodScale(info, cell, z_unit, nx, ny))
    if options.z_factor is not None and options.z_factor != 1.0:
        lines.insert(0, f"z factor: heights x {options.z_factor:g} as read, before anything "
                        "is computed (--z-factor)")
    return Resolution(method=method, z_unit=z_unit, z_unit_source=z_source, cell=cell,
                      details=tuple(lines), z_factor=options.z_factor)


# ---------------------------------------------------------------- relief (direct light)
#: Default light: the cartographic north-west light of gdaldem hillshade.
DEFAULT_LIGHT = (315.0, 45.0, 1.0)
#: Default weights of W and of the direct light; chosen by eye on the sample and shared DEMs
#: (see docs-relief.md): flat open ground renders at 0.45 + 0.55 sin 45° = 0.84.
DEFAULT_AMBIENT = 0.45
DEFAULT_DIFFUSE = 0.55
#: The default shadow length is the DEM's relief over tan(lowest light altitude), capped:
MAX_DEFAULT_SHADOW_PX = 1024
MIN_DEFAULT_SHADOW_PX = 8


@dataclass(frozen=True)
class ReliefOptions:
    """The lighting options of ``obscurance relief`` as the user wrote them.

    Attributes
    ----------
    lights : tuple of str
        ``AZIMUTH,ALTITUDE[,INTENSITY]`` in degrees; empty = 315,45.
    multidirectional : bool
        gdaldem's -multidirectional set of azimuths (225, 270, 315, 360).
    ambient, diffuse : float, optional
        Weights of W and of the direct light.
    shadows : bool
        Cast shadows.
    shadow_length : str, optional
        e.g. ``2km``, ``500m``, ``100px``; a bare number is pixels.
    sky : str, optional
        A sky model lighting the ambient term (see :mod:`obscurance.params_sky`).
    sun_size : float, optional
        Soft shadows: the lights' angular diameter in degrees (0: hard shadows).
    """

    lights: tuple[str, ...] = ()
    multidirectional: bool = False
    ambient: float | None = None
    diffuse: float | None = None
    shadows: bool = False
    shadow_length: str | None = None
    sky: str | None = None
    sun_size: float | None = None


def parse_light(text: str) -> Light:
    """``AZIMUTH,ALTITUDE[,INTENSITY]`` (degrees) as a :class:`Light`."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise ParameterError(f"--light {text}: use AZIMUTH,ALTITUDE[,INTENSITY] in degrees, "
                             "e.g. 315,45")
    azimuth, altitude = values[0] % 360.0, values[1]
    intensity = values[2] if len(values) == 3 else 1.0
    if not 0 < altitude <= 90:
        raise ParameterError(f"--light {text}: the altitude must be in (0, 90] degrees")
    if intensity < 0:
        raise ParameterError(f"--light {text}: the intensity must not be negative")
    return Light(azimuth, altitude, intensity)


def _shadow_length_m(text: str | None, cell: GroundCell, lights: tuple[Light, ...],
                     z_range_m: float | None, source: str = "") -> tuple[float, str]:
    pixel_m = min(cell.dx_m, cell.dy_m)
    if text is None:
        tan_alt = math.tan(math.radians(min(light.altitude for light in lights)))
        relief = z_range_m if z_range_m and math.isfinite(z_range_m) else 0.0
        metres = relief / max(tan_alt, 1e-6)
        capped = min(max(metres, MIN_DEFAULT_SHADOW_PX * pixel_m), MAX_DEFAULT_SHADOW_PX * pixel_m)
        how = (f"default: relief {fmt(relief)} m{source} / tan(lowest altitude)"
               + (", capped" if capped != metres else ""))
        return capped, how
    length = ground_length(text, "--shadow-length", cell)
    if length.in_pixels:
        return length.px_x * pixel_m, "--shadow-length (pixels)"
    return length.metres, "--shadow-length"


def resolve_relief(options: ReliefOptions, resolution: Resolution, info: DemInfo,
                   z_range: float | None = None,
                   stated_limits: tuple[float, float] | None = None) -> Resolution:
    """Wrap the resolved W method into a :class:`ReliefMethod`.

    Parameters
    ----------
    options : ReliefOptions
    resolution : Resolution
        The W method, resolved by :func:`resolve`.
    info : DemInfo
    z_range : float, optional
        The DEM's elevation range in its vertical unit (for the default shadow length).
    stated_limits : (float, float), optional
        Instead of ``z_range``: the lowest and highest heights as the band's statistics state
        them. The default shadow length is taken from them widened by
        :func:`~obscurance.methods.height_limits.stated_height_limits`, and every window checks its
        heights against those (stale statistics fail the run instead of cutting shadows
        short).

    Raises
    ------
    ParameterError
    """
    lights = tuple(parse_light(t) for t in options.lights) or (Light(*DEFAULT_LIGHT),)
    ambient = DEFAULT_AMBIENT if options.ambient is None else float(options.ambient)
    diffuse = DEFAULT_DIFFUSE if options.diffuse is None else float(options.diffuse)
    for name, value in (("--ambient", ambient), ("--diffuse", diffuse)):
        if not (math.isfinite(value) and value >= 0):
            raise ParameterError(f"{name} {value:g}: must be a non-negative number")
    if ambient == 0 and diffuse == 0:
        raise ParameterError("--ambient 0 --diffuse 0: every pixel would be black; give one of "
                             "them a positive weight")
    if options.multidirectional and len(lights) > 1:
        raise ParameterError("--multidirectional takes at most one --light (its altitude and "
                             "intensity; the azimuths are 225, 270, 315, 360)")
    z_m = METRES_PER_UNIT[resolution.z_unit]
    cell = resolution.cell
    rows = ground_rows(info.crs_wkt, info.transform, cell)
    dx_rows = rows.dx_at(np.array([-0.5, info.height - 0.5]))
    dx_m_min = float(min(dx_rows.min(), cell.dx_m))
    length_m, how = 0.0, ""
    heights_within = None
    if options.shadows and options.shadow_length is None and stated_limits is not None:
        heights_within = stated_height_limits(*stated_limits)
        z_range = heights_within[1] - heights_within[0]
    if options.shadows:
        length_m, how = _shadow_length_m(options.shadow_length, cell, lights,
                                         None if z_range is None else z_range * z_m,
                                         "" if heights_within is None else
                                         " (band statistics, checked)")

        reach_m = raster_reach_m(info, cell)
        if length_m > reach_m:
            length_m, how = reach_m, how + "; clamped: one pixel past the raster's diagonal"
        if length_m >= min(reach_m, MAX_DEFAULT_SHADOW_PX * min(cell.dx_m, cell.dy_m)):
            heights_within = None  # a wider range would give this length too: nothing to check
    elif options.shadow_length is not None or options.sun_size:
        raise ParameterError(f"--{'sun-size' if options.sun_size else 'shadow-length'} needs "
                             "--shadows")
    sun_size = float(options.sun_size or 0.0)
    if not 0.0 <= sun_size <= 30.0:
        raise ParameterError(f"--sun-size {sun_size:g}: give 0 to 30 degrees")
    params = ReliefParams(lights=lights, multidirectional=options.multidirectional,
                          ambient=ambient, diffuse=diffuse, shadows=options.shadows,
                          shadow_length_m=length_m, z_to_m=z_m, heights_within=heights_within,
                          sun_size=sun_size)
    method = ReliefMethod(inner=resolution.method, params=params, rows=rows, dx_m_min=dx_m_min)
    shown = params.effective_lights()
    details = list(resolution.details) + [
        "relief: I = ambient * W + diffuse * sum(intensity * max(0, n.l))"
        f"; ambient {ambient:g}, diffuse {diffuse:g}",
        "lights (azimuth, altitude, intensity): "
        + ("multidirectional " if options.multidirectional else "")
        + "; ".join(f"{x.azimuth:g},{x.altitude:g},{x.intensity:g}" for x in shown),
    ]
    if cell.geographic:
        details.append(f"gradient: dx per row, {fmt(float(dx_rows.max()))}.."
                      f"{fmt(float(dx_rows.min()))} m")
    if options.shadows:
        hx, hy = method.halo()  # reads stop at the raster's edges: that is the halo read
        hx, hy = min(hx, max(info.width, 1)), min(hy, max(info.height, 1))
        soft = f"; soft: a sun disc of {sun_size:g} deg" if sun_size else ""
        details.append(f"cast shadows: up to {fmt(length_m)} m ({how}); halo {hx} x {hy} px"
                       + soft)
    return replace(resolution, method=method, details=tuple(details))
