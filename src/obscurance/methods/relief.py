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

Cast shadows (:func:`cast_shadows`) march from each pixel towards the light, one pixel step
along the major axis at a time with linear interpolation across the minor axis, for at most
``max_length_m`` of ground; a pixel is in shadow when the terrain rises above the ray. The
result at a pixel depends only on the DEM within ``max_length_m`` of it, which is what makes
windowed runs seamless.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from rasterio.windows import Window

from ..units import GroundRows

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
    """

    lights: tuple[Light, ...] = (Light(),)
    multidirectional: bool = False
    ambient: float = 0.5
    diffuse: float = 0.6
    shadows: bool = False
    shadow_length_m: float = 0.0
    z_to_m: float = 1.0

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


def cast_shadows(z: np.ndarray, dx_m: np.ndarray, dy_m: float, light: Light,
                 max_length_m: float) -> np.ndarray:
    """Whether ``light`` is visible from each pixel (True = lit; NaN pixels are True).

    Parameters
    ----------
    z : ndarray (rows, cols)
        Elevations in metres, NaN = nodata (never blocks).
    dx_m : ndarray (rows,)
        East-west pixel size in metres per row.
    dy_m : float
    light : Light
    max_length_m : float
        Ground distance searched towards the light.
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
    """Context in pixels the direct light needs: 1 for the gradient, or the shadow length."""
    if not params.shadows or params.shadow_length_m <= 0:
        return 1, 1
    hx = int(math.ceil(params.shadow_length_m / dx_m_min)) + 2
    hy = int(math.ceil(params.shadow_length_m / rows.dy_m)) + 2
    return hx, hy


@dataclass(frozen=True)
class ReliefMethod:
    """Relief shading as a :class:`~obscurance.methods.Method`: wraps the method giving W.

    Halo: the larger of the W method's and the direct light's (:func:`relief_halo_px`);
    lattice: the W method's, so that W is computed exactly as ``run`` computes it.
    """

    inner: object
    params: ReliefParams
    rows: GroundRows
    dx_m_min: float
    name: str = "relief"
    product: str = "relief"

    @property
    def bytes_per_pixel(self) -> float:
        return float(getattr(self.inner, "bytes_per_pixel", 96.0)) + 120.0

    def halo(self) -> tuple[int, int]:
        hx, hy = self.inner.halo()
        rx, ry = relief_halo_px(self.params, self.rows, self.dx_m_min)
        return max(hx, rx), max(hy, ry)

    def lattice(self) -> tuple[int, int]:
        return self.inner.lattice()

    def compute(self, dem: np.ndarray, valid: np.ndarray, window: Window,
                lattice_origin: tuple[int, int],
                crop: tuple[slice, slice] | None = None) -> np.ndarray:
        # The direct term needs the halo (gradients, shadows), so shading is computed on the
        # whole read window and cropped at the end.
        if self.params.ambient:
            w = self.inner.compute(dem, valid, window, lattice_origin)
        else:
            w = np.where(valid, np.float32(1.0), np.float32(np.nan))
        dem = np.where(valid, dem, np.nan)
        rows = int(window.row_off) + np.arange(int(window.height))
        out = relief_shading(w, dem, self.rows.dx_at(rows), self.rows.dy_m, self.params)
        out[~valid | ~np.isfinite(w)] = np.nan
        return out if crop is None else out[crop]

    def metadata(self) -> dict[str, str]:
        p = self.params
        tags = dict(self.inner.metadata())
        tags["OBSCURANCE_PRODUCT"] = "relief"
        tags["OBSCURANCE_LIGHTS"] = ("multidirectional " if p.multidirectional else "") + ";".join(
            f"{x.azimuth:g},{x.altitude:g},{x.intensity:g}" for x in p.lights)
        tags["OBSCURANCE_AMBIENT"] = f"{p.ambient:g}"
        tags["OBSCURANCE_DIFFUSE"] = f"{p.diffuse:g}"
        tags["OBSCURANCE_SHADOW_LENGTH_M"] = f"{p.shadow_length_m:g}" if p.shadows else "none"
        return tags
