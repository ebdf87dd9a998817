"""Relief shading: the paper's lighting with light sources, on top of any obscurance method.

A. V. Smal's illumination with light sources is

.. math::

    I(P) = (I_A + I'_S(P))\\, k_A\\, W(P) + k_D\\, I_S(P),

ambient light attenuated by the obscurance :math:`W` plus direct light from the visible
sources. Here the ambient factor :math:`(I_A + I'_S) k_A` is one constant ``ambient`` (the
indirect light :math:`I'_S` of a sky-lit landscape is taken as uniform) and

.. math::

    I_S(P) = \\sum_i L_i\\, s_i(P) \\max(0, n(P) \\cdot l_i),

with ``diffuse`` = :math:`k_D`, light intensities :math:`L_i`, unit light directions
:math:`l_i`, the unit normal :math:`n` and :math:`s_i \\in \\{0, 1\\}` whether the light is
visible from :math:`P` (1 without cast shadows). :math:`I` is clipped to [0, 1].

Conventions (those of ``gdaldem hillshade``)
--------------------------------------------
* Azimuth clockwise from north (0 = north, 90 = east), altitude above the horizon, degrees.
* The normal comes from Horn's 3x3 gradient of ``dem * z_to_m`` with the ground pixel size in
  metres, ``dx_m`` per row (a geographic raster's pixels narrow towards the poles).
  A neighbour that is nodata (or outside the raster) takes the centre's value, as
  ``gdaldem -compute_edges`` does; nodata pixels stay nodata.
* ``multidirectional``: gdaldem's ``-multidirectional`` combination of the azimuths 225, 270,
  315 and 360 at one altitude, weighted per pixel by ``cos^2`` of the angle between the light's
  azimuth and the aspect (weights summing to 1).

Cast shadows (:func:`cast_shadows`) take one sweep per light, in constant work per pixel
whatever the shadow length. The raster is cut into parallel sweep lines along the light's
azimuth, one pixel apart across the major axis (the axis along which the light's direction
changes most per ground metre), anchored to the global pixel grid. Along a line, one sample
per pixel step (linear between the two pixels the line passes between), the light's ray
rises by ``tan(altitude)`` times the ground step; a running maximum of the terrain lowered by
that rise over the last ``max_length_m`` of ground (a sliding-window maximum) is the height
the terrain reaches above the ray. A pixel lies between two sweep lines and takes their
running maxima interpolated linearly at its position across them, so shadow edges are
neither jagged nor striped at any azimuth; it is in shadow when that height is above its
own. The result at a pixel depends only on the DEM within ``max_length_m`` of it (plus a
pixel), which is what makes windowed runs seamless. For a geographic raster the sweep uses
one pixel width for the whole raster (its reference latitude's): the shadow direction and
length are then off by the relative change of the pixel width, e.g. about 1 % across a 1°
tile at 45°N. :func:`cast_shadows_march` is the brute-force ray march kept as the reference.

Only the kept pixels are computed: :class:`ReliefMethod` asks the W method for the crop, and
the gradient, the Lambert terms and the shadows of the crop come from one compiled pass each
(:mod:`._relief_kernels`), the window around it being context only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from rasterio.windows import Window

from .height_limits import check_heights
from ..units import GroundRows

if TYPE_CHECKING:
    from . import Method

#: gdaldem -multidirectional's azimuths.
MULTIDIRECTIONAL_AZIMUTHS = (225.0, 270.0, 315.0, 360.0)


@dataclass(frozen=True)
class Light:
    """A distant light source.

    Attributes
    ----------
    azimuth : float
        Degrees clockwise from north the light comes from.
    altitude : float
        Degrees above the horizon, in (0, 90].
    intensity : float
        :math:`L_i`; 1 by default.
    """

    azimuth: float = 315.0
    altitude: float = 45.0
    intensity: float = 1.0


@dataclass(frozen=True)
class ReliefParams:
    """The lighting of :func:`relief_shading`.

    Attributes
    ----------
    lights : tuple of Light
        The light sources (for ``multidirectional``, only the first one's altitude and
        intensity are used).
    multidirectional : bool
        gdaldem's four weighted azimuths instead of ``lights``' azimuths.
    ambient : float
        :math:`(I_A + I'_S) k_A`, the weight of W.
    diffuse : float
        :math:`k_D`, the weight of the direct light.
    shadows : bool
        Cast shadows.
    shadow_length_m : float
        How far (ground metres) to look for terrain blocking a light.
    z_to_m : float
        Metres per DEM vertical unit.
    heights_within : (float, float), optional
        The heights (DEM unit) the shadow length was derived from, when they came from the
        band's statistics: :meth:`ReliefMethod.compute` checks the heights of every window
        against them (:func:`~.height_limits.check_heights`).
    sky : str, optional
        The sky model lighting the ambient term (:mod:`.sky_relief`); None: uniform, as W.
    sky_directions, sky_radius_m, sky_algorithm
        The sky's horizon (as ``--method horizon``'s).
    sun_size : float
        Angular diameter (degrees) of the lights' discs for soft shadows; 0: hard shadows.
    """

    lights: tuple[Light, ...] = (Light(),)
    multidirectional: bool = False
    ambient: float = 0.5
    diffuse: float = 0.6
    shadows: bool = False
    shadow_length_m: float = 0.0
    z_to_m: float = 1.0
    heights_within: tuple[float, float] | None = None
    sky: str | None = None
    sky_directions: int = 16
    sky_radius_m: float = 0.0
    sky_algorithm: str = "pyramid"
    sun_size: float = 0.0

    def effective_lights(self) -> tuple[Light, ...]:
        """The lights used: ``lights`` or the multidirectional set."""
        if not self.multidirectional:
            return self.lights
        first = self.lights[0] if self.lights else Light()
        return tuple(Light(az, first.altitude, first.intensity)
                     for az in MULTIDIRECTIONAL_AZIMUTHS)


def horn_gradient(z: np.ndarray, dx_m: np.ndarray | float, dy_m: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Horn's 3x3 gradient (as gdaldem): dz/d(east) and dz/d(north), NaN where z is NaN.

    Parameters
    ----------
    z : ndarray (rows, cols)
        Elevations in metres, NaN = nodata. Missing neighbours (nodata or beyond the array)
        take the centre's value.
    dx_m : float or ndarray (rows,)
        East-west pixel size in metres, per row.
    dy_m : float
        North-south pixel size in metres.

    Returns
    -------
    dz_de, dz_dn : ndarray of float64
    """
    z = np.asarray(z, dtype=np.float64)
    centre = z
    padded = np.pad(z, 1, mode="constant", constant_values=np.nan)
    rows, cols = z.shape

    def nb(dr: int, dc: int) -> np.ndarray:
        v = padded[1 + dr:1 + dr + rows, 1 + dc:1 + dc + cols]
        return np.where(np.isnan(v), centre, v)

    a, b, c = nb(-1, -1), nb(-1, 0), nb(-1, 1)
    d, f = nb(0, -1), nb(0, 1)
    g, h, i = nb(1, -1), nb(1, 0), nb(1, 1)
    dx = np.broadcast_to(np.asarray(dx_m, dtype=np.float64).reshape(-1, 1)
                         if np.ndim(dx_m) else np.float64(dx_m), z.shape)
    dz_de = ((c + 2 * f + i) - (a + 2 * d + g)) / (8.0 * dx)
    dz_dn = ((a + 2 * b + c) - (g + 2 * h + i)) / (8.0 * dy_m)
    return dz_de, dz_dn


def lambert(dz_de: np.ndarray, dz_dn: np.ndarray, light: Light) -> np.ndarray:
    """``max(0, n . l)`` for the surface of gradient (dz_de, dz_dn) and a light."""
    az, alt = math.radians(light.azimuth), math.radians(light.altitude)
    cos_i = ((math.sin(alt) - math.cos(alt) * (dz_de * math.sin(az) + dz_dn * math.cos(az)))
             / np.sqrt(1.0 + dz_de * dz_de + dz_dn * dz_dn))
    return np.maximum(cos_i, 0.0)


def multidirectional_weights(dz_de: np.ndarray, dz_dn: np.ndarray
                             ) -> dict[float, np.ndarray]:
    """gdaldem -multidirectional's per-pixel weights of the azimuths 225..360 (sum 1).

    ``cos^2`` of the angle between a light's direction and the aspect (flat ground: aspect
    east, as gdaldem's ``atan2(0, 0)``).
    """
    aspect = np.arctan2(-dz_dn, -dz_de)  # downslope direction, counter-clockwise from east
    weights = {}
    for az in MULTIDIRECTIONAL_AZIMUTHS:
        towards = math.radians(90.0 - az)  # the light's direction, same frame
        weights[az] = 0.5 * np.cos(aspect - towards) ** 2
    return weights


def cast_shadows(z: np.ndarray, dx_m: np.ndarray | float, dy_m: float, light: Light,
                 max_length_m: float, crop: tuple[slice, slice] | None = None,
                 origin: tuple[int, int] = (0, 0), dx_ref_m: float | None = None,
                 margin: np.ndarray | None = None) -> np.ndarray:
    """Whether ``light`` is visible from each pixel (True = lit; NaN pixels are True).

    One sweep per light along its azimuth, constant work per pixel whatever the shadow
    length (see the module docstring and :func:`._relief_kernels.shadow_sweep_kernel`).

    Parameters
    ----------
    z : ndarray (rows, cols)
        Elevations in metres, NaN = nodata (never blocks).
    dx_m : float or ndarray (rows,)
        East-west pixel size in metres per row; the sweep uses one pixel width,
        ``dx_ref_m`` (default: the mean of ``dx_m``).
    dy_m : float
    light : Light
    max_length_m : float
        Ground distance searched towards the light.
    crop : (slice, slice), optional
        The part of ``z`` whose shadows are wanted (default: all of it); the rest is context.
    origin : (int, int)
        Global (row, column) of ``z[0, 0]``: the sweep lines are anchored to the global grid,
        so windows of one raster agree bit for bit.
    dx_ref_m : float, optional
        The pixel width of the sweep (pass one value for all windows of a raster).
    margin : ndarray (float64, the crop's shape), optional: gets how high (m) the terrain
        reaches above the light's ray (-inf: nowhere)

    Returns
    -------
    ndarray of bool, the shape of ``z[crop]``.
    """
    z = np.asarray(z, dtype=np.float64)
    rows, cols = z.shape
    (r0, r1, _), (c0, c1, _) = ((crop[0].indices(rows), crop[1].indices(cols)) if crop
                                else ((0, rows, 1), (0, cols, 1)))
    lit = np.ones((max(r1 - r0, 0), max(c1 - c0, 0)), dtype=np.bool_)
    fill = margin if margin is not None else np.empty((0, 0))
    if lit.size == 0 or max_length_m <= 0:
        return lit
    dx = float(np.mean(dx_m)) if dx_ref_m is None else float(dx_ref_m)
    az, alt = math.radians(light.azimuth), math.radians(light.altitude)
    sin_az, cos_az = math.sin(az), math.cos(az)
    sin_az = 0.0 if abs(sin_az) < 1e-12 else sin_az
    cos_az = 0.0 if abs(cos_az) < 1e-12 else cos_az
    tan_alt = math.tan(alt)
    from ._relief_kernels import shadow_sweep_kernel

    if abs(sin_az) * dy_m >= abs(cos_az) * dx:  # one column per step towards the light
        step_m = dx / abs(sin_az)
        q = -dx * cos_az / (dy_m * sin_az)
        sc = 1 if sin_az > 0 else -1
        n = int(max_length_m / step_m + 1e-9)
        shadow_sweep_kernel(np.ascontiguousarray(z), origin[0], origin[1], q, sc,
                            step_m * tan_alt, n, r0, r1, c0, c1, lit, fill)
    else:  # one row per step: the same sweep on the transposed raster
        step_m = dy_m / abs(cos_az)
        q = -dy_m * sin_az / (dx * cos_az)
        sc = 1 if cos_az < 0 else -1
        n = int(max_length_m / step_m + 1e-9)
        # transposed views, not copies (a sweep line's neighbour reuses its cache lines)
        shadow_sweep_kernel(np.ascontiguousarray(z).T, origin[1], origin[0], q, sc,
                            step_m * tan_alt, n, c0, c1, r0, r1, lit.T, fill.T)
    return lit


def cast_shadows_march(z: np.ndarray, dx_m: np.ndarray, dy_m: float, light: Light,
                       max_length_m: float) -> np.ndarray:
    """The brute-force reference of :func:`cast_shadows`: a ray march from every pixel.

    One pixel step along the major axis at a time, linear interpolation across the minor
    axis, for at most ``max_length_m`` of ground; O(shadow length) per pixel.
    """
    z = np.ascontiguousarray(z, dtype=np.float64)
    lit = np.ones(z.shape, dtype=np.bool_)
    if z.size == 0 or max_length_m <= 0 or not np.isfinite(z).any():
        return lit
    az, alt = math.radians(light.azimuth), math.radians(light.altitude)
    dx = np.ascontiguousarray(np.broadcast_to(np.asarray(dx_m, dtype=np.float64).reshape(-1)
                                              if np.ndim(dx_m) else np.float64(dx_m),
                                              (z.shape[0],)))
    from ._relief_kernels import shadow_kernel

    shadow_kernel(z, dx, float(dy_m), math.sin(az), math.cos(az), math.tan(alt),
                  float(max_length_m), float(np.nanmax(z)), lit)
    return lit


def direct_light(z_m: np.ndarray, dx_m: np.ndarray, dy_m: float, params: ReliefParams
                 ) -> np.ndarray:
    """:math:`I_S`: the summed Lambertian light of the (visible) sources, NaN at nodata."""
    dz_de, dz_dn = horn_gradient(z_m, dx_m, dy_m)
    lights = params.effective_lights()
    weights = multidirectional_weights(dz_de, dz_dn) if params.multidirectional else None
    total = np.zeros(z_m.shape, dtype=np.float64)
    for light in lights:
        term = lambert(dz_de, dz_dn, light) * light.intensity
        if weights is not None:
            term = term * weights[light.azimuth]
        if params.shadows:
            term = np.where(cast_shadows(z_m, dx_m, dy_m, light, params.shadow_length_m),
                            term, 0.0)
        total += term
    total[np.isnan(z_m)] = np.nan
    return total


def relief_shading(w: np.ndarray, dem: np.ndarray, dx_m: np.ndarray, dy_m: float,
                   params: ReliefParams) -> np.ndarray:
    """:math:`I = ambient \\cdot W + diffuse \\cdot I_S`, clipped to [0, 1].

    Parameters
    ----------
    w : ndarray
        Obscurance, NaN at nodata (ignored when ``params.ambient == 0``).
    dem : ndarray
        Elevations in the DEM's vertical unit, NaN at nodata.
    dx_m : ndarray (rows,)
    dy_m : float
    params : ReliefParams

    Returns
    -------
    ndarray of float32, NaN at nodata.
    """
    z_m = np.asarray(dem, dtype=np.float64) * params.z_to_m
    out = params.diffuse * direct_light(z_m, dx_m, dy_m, params)
    if params.ambient:
        out = out + params.ambient * np.asarray(w, dtype=np.float64)
    return np.clip(out, 0.0, 1.0).astype(np.float32)


def relief_halo_px(params: ReliefParams, rows: GroundRows, dx_m_min: float) -> tuple[int, int]:
    """Context in pixels the direct light needs: 1 for the gradient, or the shadow length;
    the sky's horizon with ``--sky``."""
    from .sky import sky_halo_px

    hx = hy = 1
    if params.shadows and params.shadow_length_m > 0:
        hx = int(math.ceil(params.shadow_length_m / dx_m_min)) + 2
        hy = int(math.ceil(params.shadow_length_m / rows.dy_m)) + 2
    if params.sky is not None:
        sx, sy = sky_halo_px(params.sky_radius_m, dx_m_min, rows.dy_m, params.sky_algorithm)
        hx, hy = max(hx, sx), max(hy, sy)
    return hx, hy


@dataclass(frozen=True)
class ReliefMethod:
    """Relief shading as a :class:`~obscurance.methods.Method`: wraps the method giving W.

    Halo: the larger of the W method's and the direct light's (:func:`relief_halo_px`);
    lattice: the W method's, so that W is computed exactly as ``run`` computes it.
    """

    inner: Method
    params: ReliefParams
    rows: GroundRows
    dx_m_min: float
    name: str = "relief"
    product: str = "relief"

    @property
    def bytes_per_pixel(self) -> float:
        # W is computed first (the inner method's peak, its W kept: 4 B), then the direct
        # light: the dem and mask as read (5 B), W, the elevations in metres (float64), a
        # transposed copy for a light sweeping rows (8 B), a light's shadow and its copies
        # (3 B), the float32 result: 32 B (27 B allocated besides the dem and mask, measured
        # with tracemalloc on a 1000² window and a light sweeping rows; 22 B for one sweeping
        # columns); one byte of shadow per light is kept.
        # in turn, W kept (4 B): --sky's horizon, two S, their ratio (8 B, kept); soft shadows'
        # z in metres (8 B), two sweeps' margins and the horizon (24 B, 16 B of temporaries)
        from .sky import sky_bytes_per_pixel
        p = self.params
        lights = len(p.effective_lights()) if p.shadows else 0
        inner = float(getattr(self.inner, "bytes_per_pixel", 96.0))
        kept = (8.0 if p.sky else 0.0) + (8.0 * lights if p.shadows and p.sun_size > 0 else 0.0)
        sky_reach = max(relief_halo_px(p, self.rows, self.dx_m_min)) if p.sky else 0
        sky = (sky_bytes_per_pixel(p.sky_directions, 2, sky_reach, p.sky_algorithm) + 12.0
               if p.sky else 0.0)
        soft = 5.0 + 4.0 + kept + 8.0 + 41.0 if p.shadows and p.sun_size > 0 else 0.0
        return max(inner + 4.0, 32.0 + lights + kept, sky, soft)

    def halo(self) -> tuple[int, int]:
        hx, hy = self.inner.halo()
        rx, ry = relief_halo_px(self.params, self.rows, self.dx_m_min)
        return max(hx, rx), max(hy, ry)

    def lattice(self) -> tuple[int, int]:
        return self.inner.lattice()

    def compute(self, dem: np.ndarray, valid: np.ndarray, window: Window,
                lattice_origin: tuple[int, int],
                crop: tuple[slice, slice] | None = None) -> np.ndarray:
        """The shading of ``dem[crop]``; the rest of the window is context (gradients,
        shadows), and only the kept pixels are computed."""
        from ._relief_kernels import relief_kernel

        rows, cols = dem.shape
        if crop is None:
            crop = (slice(0, rows), slice(0, cols))
        (r0, r1, _), (c0, c1, _) = crop[0].indices(rows), crop[1].indices(cols)
        p = self.params
        if p.heights_within is not None:
            check_heights(dem[r0:r1, c0:c1], valid[r0:r1, c0:c1], p.heights_within)
        if p.ambient:
            w = np.asarray(self.inner.compute(dem, valid, window, lattice_origin, crop))
        else:
            w = np.empty((0, 0), np.float32)
        z_m = np.array(dem, dtype=np.float64)  # a new array, scaled in place
        if p.z_to_m != 1.0:
            z_m *= p.z_to_m
        z_m[~valid] = np.nan
        dx = self.rows.dx_at(int(window.row_off) + np.arange(rows))
        lights = p.effective_lights()
        use_lit = bool(p.shadows and p.shadow_length_m > 0)
        lit = np.ones((len(lights), 0, 0), np.bool_)
        soft = np.ones((len(lights), 0, 0))
        use_soft = use_lit and p.sun_size > 0
        ratio = np.ones((0, 0))
        if p.sky is not None and p.ambient:
            from .sky_relief import sky_ratio
            ratio = sky_ratio(dem, valid, dx, self.rows.dy_m, p.z_to_m, p.sky_radius_m,
                              p.sky_directions, p.sky, (lights[0].azimuth, lights[0].altitude),
                              crop, lattice_origin, p.sky_algorithm)
        if use_soft:
            from .sky_relief import soft_shadows
            soft = soft_shadows(cast_shadows, z_m, dx, self.rows.dy_m, lights, p.sun_size,
                                p.shadow_length_m, crop, lattice_origin, self.rows.dx_m)
            use_lit = False
        elif use_lit:
            lit = np.stack([cast_shadows(z_m, dx, self.rows.dy_m, light, p.shadow_length_m,
                                         crop=crop, origin=lattice_origin,
                                         dx_ref_m=self.rows.dx_m) for light in lights])
        az = np.radians([x.azimuth for x in lights])
        alt = np.radians([x.altitude for x in lights])
        towards = (np.radians(90.0 - np.array([x.azimuth for x in lights]))
                   if p.multidirectional else np.empty(0))
        out = np.empty((max(r1 - r0, 0), max(c1 - c0, 0)), np.float32)
        relief_kernel(z_m, np.ascontiguousarray(dx, dtype=np.float64), float(self.rows.dy_m),
                      r0, r1, c0, c1, np.sin(az), np.cos(az), np.sin(alt), np.cos(alt),
                      np.array([x.intensity for x in lights], np.float64), towards, lit,
                      use_lit, w, float(p.ambient), float(p.diffuse),
                      out, soft, use_soft, ratio, ratio.size > 0)
        return out

    def metadata(self) -> dict[str, str]:
        p = self.params
        tags = dict(self.inner.metadata())
        tags["OBSCURANCE_PRODUCT"] = "relief"
        tags["OBSCURANCE_LIGHTS"] = ("multidirectional " if p.multidirectional else "") + ";".join(
            f"{x.azimuth:g},{x.altitude:g},{x.intensity:g}" for x in p.lights)
        tags["OBSCURANCE_AMBIENT"] = f"{p.ambient:g}"
        tags["OBSCURANCE_DIFFUSE"] = f"{p.diffuse:g}"
        tags["OBSCURANCE_SHADOW_LENGTH_M"] = f"{p.shadow_length_m:g}" if p.shadows else "none"
        if p.shadows and p.sun_size > 0:
            tags["OBSCURANCE_SUN_SIZE_DEG"] = f"{p.sun_size:g}"
        if p.sky is not None:
            tags["OBSCURANCE_SKY_MODEL"] = p.sky
            tags["OBSCURANCE_SKY_DIRECTIONS"] = str(p.sky_directions)
            tags["OBSCURANCE_SKY_RADIUS_M"] = f"{p.sky_radius_m:.10g}"
        return tags
