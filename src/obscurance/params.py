"""Resolving the user's parameters (text with units) into a method in pixels and z units.

Defaults (documented in the README) derive from one ground scale S: 32 pixels' worth of
ground, square on the ground (for a geographic DEM the ground size of a pixel is taken at the
raster's centre latitude, see :mod:`obscurance.units`), clamped to the raster for tiny rasters.

* method: ``multiscale`` (:mod:`obscurance.methods.multiscale`): pieces
  ``DEFAULT_BASE_PER_SCALE`` × S × 1, 2 (S, 2S), near-field steps
  ``DEFAULT_NEAR_PER_SCALE`` × S (S/16, S/8, S/4) and its fitted weights;
* spline: pieces ``SPLINE_PIECE_PER_SCALE`` × S, C = ``SPLINE_OFFSET_PER_PIECE`` × piece and
  k = ``SPLINE_DECAY_PIECES`` / piece (its own calibration against the integral);
* horizon: radius ``DEFAULT_RADIUS_PIECES`` × S, k = ``DEFAULT_HORIZON_DECAY_PIECES`` / S per
  metre of 3-D distance, 16 directions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .errors import ParameterError
from .io.reading import DemInfo
from .methods import (HorizonMethod, HorizonParams, Method, MultiscaleMethod, MultiscaleParams,
                      SplineMethod, SplineParams)
from .optiontable import check_method_options
from .projscale import scale_report
from .methods.height_limits import stated_height_limits
from .methods.relief import Light, ReliefMethod, ReliefParams
from .units import (HORIZONTAL_UNITS, METRES_PER_UNIT, GroundCell, ground_cell, ground_length,
                    ground_rows, length_to_unit, normalise_unit, parse_length, parse_rate,
                    rate_to_unit, vertical_unit_from_crs)

#: The ground scale S: 32 pixels' worth of ground.
DEFAULT_PIECE_PX = 32
#: The spline method's defaults, from its own calibration against the horizon integral
#: (README, "Calibration": the best pooled fit, scored leave-one-DEM-out): pieces of S / 2,
#: C = SPLINE_OFFSET_PER_PIECE × piece, k = SPLINE_DECAY_PIECES / piece (on the ground).
SPLINE_PIECE_PER_SCALE = 0.5
SPLINE_OFFSET_PER_PIECE = -0.00503
SPLINE_DECAY_PIECES = 0.887

VERTICAL_UNITS = ("m", "cm", "km", "ft", "us-ft")
PIECE_UNITS = HORIZONTAL_UNITS
DEFAULT_RADIUS_PIECES = 3.0
DEFAULT_HORIZON_DECAY_PIECES = 1.0
DEFAULT_DIRECTIONS = 16
METHODS = ("spline", "horizon", "multiscale")
@dataclass(frozen=True)
class MethodOptions:
    """A method's parameters as the user wrote them (None = default).

    Attributes
    ----------
    method : str
        ``spline``, ``horizon`` or ``multiscale``.
    piece_size : str, optional
        e.g. ``32px``, ``500m``, ``1600ft``, ``0.01deg``; a bare number is pixels.
    offset : str, optional
        C, e.g. ``-2m``; a bare number is in the DEM's vertical unit.
    decay : str, optional
        k, e.g. ``0.05/m``; a bare number is per DEM vertical unit.
    z_unit : str, optional
        ``m``, ``ft`` or ``us-ft``: overrides the vertical unit the file declares.
    directions : int, optional
        Horizon method: azimuths.
    radius : str, optional
        Horizon method: search radius, e.g. ``100m``, ``0.01deg``; a bare number is pixels.
    horizon_algorithm : str, optional
        Horizon method: ``pyramid`` (default) or ``exact``.
    z_factor : float, optional
        Vertical exaggeration: the heights are multiplied by it as they are read, before
        anything is computed (see :func:`~obscurance.io.reading.with_z_factor`).
    """

    method: str = "multiscale"
    piece_size: str | None = None
    offset: str | None = None
    decay: str | None = None
    z_unit: str | None = None
    directions: int | None = None
    radius: str | None = None
    horizon_algorithm: str | None = None
    z_factor: float | None = None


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
        return [f"ground pixel: {_fmt(cell.dx_m)} m x {_fmt(cell.dy_m)} m{where}", *scaled,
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


def _piece_pixels(text: str | None, cell: GroundCell, info: DemInfo) -> tuple[int, int]:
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


def _fmt(value: float) -> str:
    return f"{value:.4g}"


def _metres_and_unit(label: str, value_m: float, value_unit: float, unit: str,
                     per: bool = False) -> str:
    """``label = <value> m = <value> <unit>`` for the report; once when the unit is metres."""
    slash = "/" if per else ""
    text = f"{label} = {_fmt(value_m)} {slash}m"
    return text if unit == "m" else f"{text} = {_fmt(value_unit)} {slash}{unit}"


def _decay(text: str, z_unit: str) -> float:
    """``--decay`` in per-z-unit (a bare number already is)."""
    q = parse_rate(text, VERTICAL_UNITS)
    decay = q.value if q.unit is None else rate_to_unit(q, z_unit)
    if decay < 0:
        raise ParameterError(f"--decay {text}: must not be negative")
    return decay


def resolve(options: MethodOptions, info: DemInfo) -> Resolution:
    """Resolve ``options`` for the DEM ``info`` describes.

    Raises
    ------
    ParameterError
        Unknown method or unit, unreadable numbers, sizes out of range.
    """
    if options.method not in METHODS:
        raise ParameterError(f"unknown method {options.method!r}; use one of {', '.join(METHODS)}")
    check_method_options(options)
    if options.z_factor is not None and not (math.isfinite(options.z_factor)
                                             and options.z_factor > 0):
        raise ParameterError(f"--z-factor {options.z_factor:g}: must be a positive number")
    z_unit, z_source = resolve_z_unit(info, options.z_unit)
    cell = ground_cell(info.crs_wkt, info.transform, info.width, info.height)
    nx, ny = _piece_pixels(options.piece_size, cell, info)
    if options.method == "spline" and options.piece_size is None:
        nx = max(2, round(nx * SPLINE_PIECE_PER_SCALE))
        ny = max(2, round(ny * SPLINE_PIECE_PER_SCALE))
    piece_m = math.sqrt(nx * cell.dx_m * ny * cell.dy_m)
    method: Method
    if options.method == "horizon":
        method, lines = _resolve_horizon(options, info, cell, z_unit, piece_m)
    elif options.method == "multiscale":
        method, lines = _resolve_multiscale(options, cell, z_unit, nx, ny)
    else:
        method, lines = _resolve_spline(options, cell, z_unit, nx, ny, piece_m)
    if options.z_factor is not None and options.z_factor != 1.0:
        lines.insert(0, f"z factor: heights x {options.z_factor:g} as read, before anything "
                        "is computed (--z-factor)")
    return Resolution(method=method, z_unit=z_unit, z_unit_source=z_source, cell=cell,
                      details=tuple(lines), z_factor=options.z_factor)


def _resolve_spline(options: MethodOptions, cell: GroundCell, z_unit: str, nx: int, ny: int,
                    piece_m: float) -> tuple[SplineMethod, list[str]]:
    """The paper's method: pieces of ``nx`` x ``ny`` px, C and k in the DEM's vertical unit."""
    z_m = METRES_PER_UNIT[z_unit]
    if options.offset is None:
        offset = SPLINE_OFFSET_PER_PIECE * piece_m / z_m
    else:
        q = parse_length(options.offset, VERTICAL_UNITS)
        offset = q.value if q.unit is None else length_to_unit(q, z_unit)
    decay = SPLINE_DECAY_PIECES / piece_m * z_m if options.decay is None else _decay(
        options.decay, z_unit)
    params = SplineParams(piece_x=nx, piece_y=ny, offset=offset, decay=decay)
    lines = [
        f"method: spline; piece {nx} x {ny} px = {_fmt(nx * cell.dx_m)} m x "
        f"{_fmt(ny * cell.dy_m)} m",
        _metres_and_unit("offset C", offset * z_m, offset, z_unit),
        _metres_and_unit("decay k", decay / z_m, decay, z_unit, per=True),
    ]
    return SplineMethod(params=params), lines


def _resolve_multiscale(options: MethodOptions, cell: GroundCell, z_unit: str, nx: int,
                        ny: int) -> tuple[MultiscaleMethod, list[str]]:
    """The multiscale method; ``nx`` x ``ny`` px is the ground scale S (the default piece)."""
    from .methods.multiscale import DEFAULT_BASE_PER_SCALE, DEFAULT_LEVELS, near_steps

    z_m = METRES_PER_UNIT[z_unit]
    base_x = max(2, round(nx * DEFAULT_BASE_PER_SCALE))
    base_y = max(2, round(ny * DEFAULT_BASE_PER_SCALE))
    near_x, near_y = near_steps(nx, ny)
    params = MultiscaleParams(base_x=base_x, base_y=base_y, levels=DEFAULT_LEVELS,
                              pixel_x=cell.dx_m / z_m, pixel_y=cell.dy_m / z_m,
                              near_x=near_x, near_y=near_y)
    pieces = params.pieces()
    lines = [f"method: multiscale; pieces {', '.join(f'{p.piece_x}x{p.piece_y}' for p in pieces)}"
             f" px ({_fmt(pieces[0].piece_x * cell.dx_m)} .. "
             f"{_fmt(pieces[-1].piece_x * cell.dx_m)} m)",
             f"near field at {', '.join(str(x) for x in near_x)} px; {params.terms()} fitted "
             "weights (the hemisphere each distance newly hides, 8 directions)"]
    return MultiscaleMethod(params=params), lines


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


def _resolve_horizon(options: MethodOptions, info: DemInfo, cell: GroundCell, z_unit: str,
                     scale_m: float) -> tuple[HorizonMethod, list[str]]:
    """The horizon method; ``scale_m`` is the ground scale S (the default piece size)."""
    from .methods.horizon import horizon_halo_px

    z_m = METRES_PER_UNIT[z_unit]
    directions = DEFAULT_DIRECTIONS if options.directions is None else int(options.directions)
    if directions < 1:
        raise ParameterError(f"--directions {directions}: must be at least 1")
    if options.radius is None:
        radius_m = DEFAULT_RADIUS_PIECES * scale_m
    else:
        radius_m = ground_length(options.radius, "--radius", cell).metres
    reach_m = raster_reach_m(info, cell)
    clamped = radius_m > reach_m
    radius_m = min(radius_m, reach_m)
    if options.decay is None:
        decay_m = DEFAULT_HORIZON_DECAY_PIECES / scale_m
    else:
        decay_m = _decay(options.decay, z_unit) / z_m
    algorithm = options.horizon_algorithm or "pyramid"
    if algorithm not in ("pyramid", "exact"):
        raise ParameterError(f"--horizon-algorithm {algorithm}: use pyramid or exact")
    rows = ground_rows(info.crs_wkt, info.transform, cell)
    dx_min = float(np.min(rows.dx_at(np.array([0, max(info.height - 1, 0)]))))
    # No window reads beyond the raster: a halo wider than it is the raster (the report and
    # the memory planning say what is read)
    hx, hy = horizon_halo_px(radius_m, dx_min, cell.dy_m, algorithm)
    halo = (min(hx, max(info.width, 1)), min(hy, max(info.height, 1)))
    params = HorizonParams(directions=directions, radius_m=radius_m, decay_per_m=decay_m,
                           z_to_m=z_m, algorithm=algorithm)
    lines = [f"method: horizon ({algorithm}); {directions} directions, radius "
             f"{_fmt(radius_m)} m (halo {halo[0]} x {halo[1]} px)"
             + (" (clamped: one pixel past the raster's diagonal)" if clamped else ""),
             _metres_and_unit("decay k", decay_m, decay_m * z_m, z_unit, per=True)]
    return HorizonMethod(params=params, rows=rows, halo_px=halo), lines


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
        how = (f"default: relief {_fmt(relief)} m{source} / tan(lowest altitude)"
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
        details.append(f"gradient: dx per row, {_fmt(float(dx_rows.max()))}.."
                      f"{_fmt(float(dx_rows.min()))} m")
    if options.shadows:
        hx, hy = method.halo()  # reads stop at the raster's edges: that is the halo read
        hx, hy = min(hx, max(info.width, 1)), min(hy, max(info.height, 1))
        soft = f"; soft: a sun disc of {sun_size:g} deg" if sun_size else ""
        details.append(f"cast shadows: up to {_fmt(length_m)} m ({how}); halo {hx} x {hy} px"
                       + soft)
    return replace(resolution, method=method, details=tuple(details))
