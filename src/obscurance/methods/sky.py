r"""Sky light: the irradiance of a surface point by the whole sky above its horizon.

For a surface point :math:`P` with unit normal :math:`n` and a sky of radiance
:math:`L(\varphi, e)` (azimuth :math:`\varphi`, elevation :math:`e`),

.. math::

    S(P) = \frac{\int_{e > \max(0, h(\varphi))} L(\varphi, e)\, \max(0, n \cdot d)\,
                 d\Omega}{\int_{e > 0} L(\varphi, e)\, \sin e\, d\Omega},

:math:`h(\varphi)` the elevation of :math:`P`'s horizon in azimuth :math:`\varphi` (the
highest terrain within ``radius_m``), :math:`d` the direction of :math:`(\varphi, e)`: the
sky :math:`P` sees, above its horizon and its tangent plane, relative to a flat open plain
under the same sky. A flat open plain is 1; an open plane of slope :math:`\alpha` under a
uniform sky :math:`(1 + \cos\alpha)/2`; sun-facing slopes under a clear sky exceed 1.

Skies (:data:`MODELS`)
----------------------
* ``uniform``: :math:`L = 1`.
* ``overcast``: the CIE standard overcast sky, :math:`L \propto 1 + 2 \sin e`.
* ``clear``: the CIE clear sky, :math:`L \propto (0.91 + 10 e^{-3\gamma} + 0.45
  \cos^2\gamma)(1 - e^{-0.32 / \cos Z})`, :math:`\gamma` the angle to the sun,
  :math:`Z = \pi/2 - e` the zenith angle.

Discretisation
--------------
The horizon comes from ``directions`` azimuths :math:`\varphi_a = 2\pi a / N` (first north,
clockwise, as ``--method horizon``); azimuth :math:`a` stands for the sector
:math:`[\varphi_a - \pi/N, \varphi_a + \pi/N)`, in which its horizon is taken constant. With
:math:`n \propto (-g_x, -g_y, 1)` (the gradient by central differences, as the horizon
method) and :math:`d = (\cos e \sin\varphi, \cos e \cos\varphi, \sin e)`,
:math:`n \cdot d = (\sin e - \cos e\, (g_x \sin\varphi + g_y \cos\varphi)) / |(-g_x, -g_y,
1)|`, so per sector three tables of the sky, integrated over the sector's azimuths and from
an elevation :math:`e` to the zenith,

.. math::

    T_1(e) = \iint L \sin e \cos e, \quad T_s(e) = \iint L \cos^2 e \sin\varphi,
    \quad T_c(e) = \iint L \cos^2 e \cos\varphi,

give the sector's share :math:`(T_1 - g_x T_s - g_y T_c)(e_a) / |(-g_x, -g_y, 1)|` with
:math:`e_a` the highest of the horizon, the tangent plane (:math:`\tan e = g \cdot
(\sin\varphi_a, \cos\varphi_a)`) and the horizontal. The tables are closed forms for the
uniform and overcast skies and a quadrature (4-point Gauss-Legendre per elevation step, at
least 256 azimuths around the circle) for the clear sky; they are tabulated at 1025
elevations evenly spaced in :math:`u = \tan e / (1 + \tan e)` and interpolated linearly
(error ~1e-6). The normaliser is :math:`\sum_a T_1(0)`, so a flat open plain is 1 exactly.

The horizon (:class:`HorizonSampler`)
-------------------------------------
The one place the terrain is sampled: the elevation tangent of the horizon per pixel and
azimuth, the running maximum of the horizon method's own samples
(:mod:`._horizon_sampler`: exact samples for the first 20 steps, 10 per octave of distance
beyond from the far field's sliding-window maxima centred on the ray: no grid, cost
logarithmic in the radius; ``algorithm="exact"``: one sample per pixel step, the
reference), with the horizon method's schedule (:func:`.horizon.sample_schedule`) and halo
(:func:`sky_halo_px` is :func:`.horizon.horizon_halo_px`), at 20 exact samples and 10 an
octave (:data:`SKY_NEAR_PX`). Everything else is a function of
those tangents and the gradient; :meth:`HorizonSampler.illumination` turns each row's
tangents into the azimuths' shares as they come, so no tangent is stored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from rasterio.windows import Window

from ..units import GroundRows
from .horizon import (ALGORITHMS, azimuths, far_field, horizon_halo_px, rows_on_threads,
                      sample_schedule)

#: The far field's schedule of the sky's rays (exact samples, far samples per octave): the one
#: its accuracy against the quadrature was measured with (``docs/sky.md``; the horizon method's
#: default, :data:`.horizon.DEFAULT_NEAR_PX`, is finer since its bands' distances matter too).
SKY_NEAR_PX, SKY_PER_OCTAVE = 20, 10

__all__ = ["MODELS", "SKY_NEAR_PX", "SKY_PER_OCTAVE", "HorizonSampler", "SkyMethod", "SkyParams",
           "horizon_tangents", "sky_halo_px", "sky_illumination", "sky_tables",
           "sun_disc_fraction"]

#: The sky models.
MODELS = ("uniform", "overcast", "clear")
#: Elevation nodes of the tables (evenly spaced in u = tan e / (1 + tan e)).
TABLE_NODES = 1025
#: Fewest azimuths around the circle of the clear sky's quadrature.
CLEAR_AZIMUTHS = 256


# ---------------------------------------------------------------- the skies
def sky_radiance(model: str, azimuth: np.ndarray, elevation: np.ndarray,
                 sun: tuple[float, float] = (315.0, 45.0)) -> np.ndarray:
    """The radiance :math:`L` of ``model`` in the directions (radians), up to a factor.

    ``sun``: azimuth and altitude in degrees (the clear sky's).
    """
    azimuth, elevation = np.broadcast_arrays(np.asarray(azimuth, float),
                                             np.asarray(elevation, float))
    if model == "uniform":
        return np.ones(azimuth.shape)
    if model == "overcast":
        return (1.0 + 2.0 * np.sin(elevation)) / 3.0
    if model == "clear":
        saz, salt = math.radians(sun[0]), math.radians(sun[1])
        cos_g = (np.sin(elevation) * math.sin(salt)
                 + np.cos(elevation) * math.cos(salt) * np.cos(azimuth - saz))
        gamma = np.arccos(np.clip(cos_g, -1.0, 1.0))
        with np.errstate(divide="ignore", over="ignore"):
            gradation = 1.0 - np.exp(-0.32 / np.sin(np.maximum(elevation, 0.0)))
        return (0.91 + 10.0 * np.exp(-3.0 * gamma) + 0.45 * cos_g ** 2) * gradation
    raise ValueError(f"unknown sky model {model!r} (one of {', '.join(MODELS)})")


def _nodes() -> tuple[np.ndarray, np.ndarray]:
    u = np.linspace(0.0, 1.0, TABLE_NODES)
    return u, np.arctan2(u, 1.0 - u)


def sky_tables(model: str, directions: int, sun: tuple[float, float] = (315.0, 45.0)
               ) -> np.ndarray:
    """The tables ``[a, j, (T1, Ts, Tc)]`` of ``model`` (see the module docstring).

    Returns
    -------
    ndarray (directions, TABLE_NODES, 3) of float64
    """
    nd = int(directions)
    width = 2.0 * math.pi / nd
    az = width * np.arange(nd)
    _, e = _nodes()
    out = np.empty((nd, TABLE_NODES, 3))
    if model in ("uniform", "overcast"):
        c, s = np.cos(e), np.sin(e)
        t1 = c * c / 2.0
        t2 = (math.pi / 2.0 - e) / 2.0 - np.sin(2.0 * e) / 4.0
        if model == "overcast":
            t1 = (t1 + 2.0 * (1.0 - s ** 3) / 3.0) / 3.0
            t2 = (t2 + 2.0 * c ** 3 / 3.0) / 3.0
        # the sector's integrals of 1, sin(phi) and cos(phi)
        chord = 2.0 * math.sin(width / 2.0) if nd > 1 else 0.0
        out[:, :, 0] = width * t1[None, :]
        out[:, :, 1] = chord * np.sin(az)[:, None] * t2[None, :]
        out[:, :, 2] = chord * np.cos(az)[:, None] * t2[None, :]
        return out
    if model != "clear":
        raise ValueError(f"unknown sky model {model!r} (one of {', '.join(MODELS)})")
    sub = max(1, -(-CLEAR_AZIMUTHS // nd))
    phi = az[:, None] + width * ((np.arange(sub) + 0.5) / sub - 0.5)[None, :]  # (nd, sub)
    x, w = np.polynomial.legendre.leggauss(4)
    lo, hi = e[:-1], e[1:]
    ee = (lo[:, None] + hi[:, None]) / 2.0 + (hi - lo)[:, None] / 2.0 * x[None, :]  # (J-1, 4)
    ww = (hi - lo)[:, None] / 2.0 * w[None, :]
    rad = sky_radiance(model, phi[:, :, None, None], ee[None, None], sun)  # (nd, sub, J-1, 4)
    ce, se = np.cos(ee), np.sin(ee)
    dphi = width / sub
    f1 = np.einsum("asjq,jq->aj", rad, ww * se * ce) * dphi
    f2 = np.einsum("asjq,jq->asj", rad, ww * ce * ce) * dphi
    fs = np.einsum("asj,as->aj", f2, np.sin(phi))
    fc = np.einsum("asj,as->aj", f2, np.cos(phi))
    for m, f in enumerate((f1, fs, fc)):
        out[:, -1, m] = 0.0
        out[:, :-1, m] = np.cumsum(f[:, ::-1], axis=1)[:, ::-1]
    return out


# ---------------------------------------------------------------- the horizon (the seam)
def _check_algorithm(algorithm: str) -> None:
    if algorithm not in ALGORITHMS:
        raise ValueError(f"unknown horizon algorithm {algorithm!r} (pyramid or exact)")


def _terrain(dem: np.ndarray, valid: np.ndarray, dx_m: np.ndarray) -> tuple[np.ndarray,
                                                                               np.ndarray]:
    dem = np.asarray(dem)
    valid = np.asarray(valid, dtype=bool)
    if dem.ndim != 2 or valid.shape != dem.shape:
        raise ValueError("dem must be 2-D and valid must have the same shape")
    dx = np.array(dx_m, dtype=np.float64).reshape(-1)
    if dx.shape[0] != dem.shape[0] or not (np.all(np.isfinite(dx)) and np.all(dx > 0)):
        raise ValueError("dx_m must have one finite entry > 0 per row")
    z = np.array(dem, dtype=np.float64)  # a new array, nodata = -inf
    z[~(valid & np.isfinite(z))] = -np.inf
    return z, dx


def _crop(crop: tuple[slice, slice] | None, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    rows, cols = shape
    if crop is None:
        return 0, rows, 0, cols
    (r0, r1, _), (c0, c1, _) = crop[0].indices(rows), crop[1].indices(cols)
    return r0, max(r0, r1), c0, max(c0, c1)


class HorizonSampler:
    """The one place the terrain is sampled for the sky: horizon elevation tangents of a
    window's pixels in any azimuths (see the module docstring, "The horizon").

    Built once per window (the horizon method's far field: sliding-window maxima of the
    heights), then asked for the tangents of any azimuths (:meth:`tangents`) or for S
    (:meth:`illumination`: the tangents turned into the sky's shares as they are computed,
    none stored).

    Parameters
    ----------
    z : ndarray (rows, cols) of float64
        Heights in units of ``1 / z_to_m`` metres, nodata = ``-inf`` (not modified).
    dx_m : ndarray (rows,)
        Column spacing per row, metres.
    dy_m, z_to_m, radius_m : float
        Row spacing (m), metres per unit, the ground distance searched.
    origin : (int, int)
        Global (row, column) of ``z[0, 0]``. The tangents do not depend on it (the far
        field's windows move with each pixel); kept for callers that pass it.
    algorithm : {"pyramid", "exact"}
        The horizon method's far field (see :mod:`.horizon`), or one sample per pixel step.
    threads : int, optional
    """

    def __init__(self, z: np.ndarray, dx_m: np.ndarray, dy_m: float, z_to_m: float,
                 radius_m: float, origin: tuple[int, int] = (0, 0),
                 algorithm: str = "pyramid", threads: int | None = None) -> None:
        _check_algorithm(algorithm)
        self.z, self.dx = z, np.ascontiguousarray(dx_m, dtype=np.float64)
        self.dy_m, self.z_to_m, self.radius_m = float(dy_m), float(z_to_m), float(radius_m)
        self.origin = (int(origin[0]), int(origin[1]))
        self.threads = threads
        self.near, self.coarse, levels = sample_schedule(self.radius_m, float(self.dx.min()),
                                                         self.dy_m, algorithm, SKY_NEAR_PX,
                                                         SKY_PER_OCTAVE)
        self.far = far_field(z, levels, threads)

    def tangents(self, sin_a: np.ndarray, cos_a: np.ndarray,
                 crop: tuple[slice, slice] | None = None) -> np.ndarray:
        """``max_k (h_k - h_P) / d_k`` over the samples of each pixel's ray in each azimuth
        (clockwise from north: ``sin`` east, ``cos`` north), float32 ``(N, crop rows, crop
        cols)``; ``-inf`` where no sample is terrain or P is nodata. Depends only on data
        within :func:`sky_halo_px` of each pixel."""
        from ._sky_kernels import tangent_rows

        r0, r1, c0, c1 = _crop(crop, self.z.shape)
        out = np.empty((len(sin_a), r1 - r0, c1 - c0), np.float32)
        if out.size == 0:
            return out
        sa = np.ascontiguousarray(sin_a, dtype=np.float64)
        ca = np.ascontiguousarray(cos_a, dtype=np.float64)

        def job(first: int, end: int) -> None:
            tangent_rows(self.z, self.z_to_m, self.dx, self.dy_m, self.radius_m, sa, ca,
                         self.near, self.coarse, self.far, r0, first, end, c0, c1, out)

        rows_on_threads(r0, r1, self.threads, job, "sky")
        return out


    def illumination(self, sin_a: np.ndarray, cos_a: np.ndarray, tables: np.ndarray,
                     norm: np.ndarray, crop: tuple[slice, slice] | None = None) -> np.ndarray:
        """S of each sky of ``tables`` (:func:`sky_tables` of the azimuths ``sin_a, cos_a``,
        stacked; ``norm`` their flat open plain's sums), float32 ``(skies, crop rows, crop
        cols)``, NaN at nodata: the tangents of :meth:`tangents`, turned into the azimuths'
        shares as they are computed (none is stored)."""
        from ._sky_kernels import sky_light_rows

        r0, r1, c0, c1 = _crop(crop, self.z.shape)
        out = np.empty((tables.shape[0], r1 - r0, c1 - c0), np.float32)
        if out.size == 0:
            return out
        sa = np.ascontiguousarray(sin_a, dtype=np.float64)
        ca = np.ascontiguousarray(cos_a, dtype=np.float64)
        tab = np.ascontiguousarray(tables, dtype=np.float64)
        nrm = np.ascontiguousarray(norm, dtype=np.float64)

        def job(first: int, end: int) -> None:
            sky_light_rows(self.z, self.z_to_m, self.dx, self.dy_m, self.radius_m, sa, ca,
                           self.near, self.coarse, self.far, tab, nrm, r0, first, end, c0, c1,
                           out)

        rows_on_threads(r0, r1, self.threads, job, "sky")
        return out


def horizon_tangents(z: np.ndarray, dx_m: np.ndarray, dy_m: float, z_to_m: float,
                     radius_m: float, sin_a: np.ndarray, cos_a: np.ndarray,
                     crop: tuple[slice, slice] | None = None, origin: tuple[int, int] = (0, 0),
                     algorithm: str = "pyramid", threads: int | None = None) -> np.ndarray:
    """:meth:`HorizonSampler.tangents` of a sampler built for these arguments."""
    return HorizonSampler(z, dx_m, dy_m, z_to_m, radius_m, origin, algorithm,
                          threads).tangents(sin_a, cos_a, crop)


def sky_halo_px(radius_m: float, dx_m_min: float, dy_m: float, algorithm: str = "pyramid"
                ) -> tuple[int, int]:
    """Context (x, y) in pixels around a window for :func:`horizon_tangents` (and S): the
    horizon method's for the same radius."""
    return horizon_halo_px(radius_m, dx_m_min, dy_m, algorithm, SKY_NEAR_PX, SKY_PER_OCTAVE)


# ---------------------------------------------------------------- S
def sky_illumination(dem: np.ndarray, valid: np.ndarray, dx_m: np.ndarray, dy_m: float,
                     z_to_m: float, radius_m: float, directions: int,
                     models: tuple[str, ...] = ("uniform",),
                     sun: tuple[float, float] = (315.0, 45.0),
                     crop: tuple[slice, slice] | None = None, origin: tuple[int, int] = (0, 0),
                     algorithm: str = "pyramid", threads: int | None = None) -> np.ndarray:
    """S of each sky in ``models``, float32 ``(len(models), *dem[crop].shape)``, NaN at nodata.

    Parameters are those of :func:`~obscurance.methods.horizon.horizon_obscurance`
    (heights ``dem`` in units of ``1 / z_to_m`` m, ``valid`` the data mask, ``dx_m`` per row,
    metres) and ``models`` (:data:`MODELS`), ``sun`` (degrees: azimuth clockwise from north,
    altitude) for the clear sky. The inputs are not modified; the result does not depend on
    the threads and, with the halo of :func:`sky_halo_px`, not on the window.
    """
    if not (math.isfinite(radius_m) and radius_m >= 0 and math.isfinite(dy_m) and dy_m > 0
            and math.isfinite(z_to_m) and z_to_m > 0):
        raise ValueError("radius_m must be finite and >= 0; dy_m and z_to_m finite and > 0")
    if int(directions) != directions or int(directions) < 1:
        raise ValueError("directions must be a positive integer")
    z, dx = _terrain(dem, valid, dx_m)
    r0, r1, c0, c1 = _crop(crop, z.shape)
    sin_a, cos_a = azimuths(int(directions))
    tables = np.ascontiguousarray(np.stack([sky_tables(m, int(directions), sun)
                                            for m in models]))
    norm = tables[:, :, 0, 0].sum(axis=1)
    if (r1 - r0) * (c1 - c0) == 0:
        return np.empty((len(models), r1 - r0, c1 - c0), np.float32)
    sampler = HorizonSampler(z, dx, dy_m, z_to_m, radius_m, origin, algorithm, threads)
    return sampler.illumination(sin_a, cos_a, tables, norm, crop)


def sun_disc_fraction(tangent: np.ndarray, altitude_deg: float, diameter_deg: float
                      ) -> np.ndarray:
    """The visible fraction of a sun disc of angular ``diameter_deg`` centred at
    ``altitude_deg`` above a horizon of elevation tangent ``tangent`` (level across the
    disc; -inf or NaN: no horizon, 1), float64 of ``tangent``'s shape."""
    from ._sky_kernels import disc_fraction

    t = np.ascontiguousarray(tangent, dtype=np.float32)
    flat = t.reshape(1, -1) if t.ndim != 2 else t
    out = np.empty(flat.shape)
    alt = math.radians(altitude_deg)
    disc_fraction(flat, math.sin(alt), math.cos(alt), math.radians(diameter_deg) / 2.0, out)
    return out.reshape(t.shape)


# ---------------------------------------------------------------- the adapter for the tiler
@dataclass(frozen=True)
class SkyParams:
    """Parameters of ``obscurance sky``, in metres and degrees."""

    model: str
    directions: int
    radius_m: float
    z_to_m: float
    sun: tuple[float, float] = (315.0, 45.0)
    algorithm: str = "pyramid"

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"unknown sky model {self.model!r}")
        if self.directions < 1:
            raise ValueError("at least one direction")
        if not (self.radius_m > 0 and math.isfinite(self.radius_m)):
            raise ValueError("the radius must be positive")
        _check_algorithm(self.algorithm)


def sky_bytes_per_pixel(directions: int, skies: int = 1, reach_px: float = 0.0,
                        algorithm: str = "pyramid") -> float:
    """Peak working bytes per read pixel: the DEM as read and its mask (5 B), the float64
    copy (8 B), the horizon method's far field for rays of ``reach_px`` pixels (12 B a level,
    20 B beyond level 8, with 5 % for its margin; none for the exact march), the result
    (4 B a sky), and slack (8 B). No tangent is stored (:meth:`HorizonSampler.illumination`),
    so the directions cost no memory."""
    from ._horizon_sampler import far_field_bytes_per_pixel

    levels = sample_schedule(float(reach_px), 1.0, 1.0, algorithm, SKY_NEAR_PX, SKY_PER_OCTAVE)[2]
    return 21.0 + 1.05 * far_field_bytes_per_pixel(levels) + 4.0 * skies


@dataclass(frozen=True)
class SkyMethod:
    """Sky light S (:func:`sky_illumination`) as a :class:`~obscurance.methods.Method`."""

    params: SkyParams
    rows: GroundRows
    halo_px: tuple[int, int]
    name: str = "sky"
    product: str = "sky"
    threaded: bool = True

    @property
    def bytes_per_pixel(self) -> float:
        # (the halo: the radius in pixels and a little more, an upper bound of the reach)
        return sky_bytes_per_pixel(self.params.directions, 1, max(self.halo_px),
                                   self.params.algorithm)

    def halo(self) -> tuple[int, int]:
        return self.halo_px

    def lattice(self) -> tuple[int, int]:
        return 1, 1

    def compute(self, dem: np.ndarray, valid: np.ndarray, window: Window,
                lattice_origin: tuple[int, int],
                crop: tuple[slice, slice] | None = None) -> np.ndarray:
        p = self.params
        dx = self.rows.dx_at(int(window.row_off) + np.arange(dem.shape[0]))
        return sky_illumination(dem, valid, dx, self.rows.dy_m, p.z_to_m, p.radius_m,
                                p.directions, (p.model,), p.sun, crop, lattice_origin,
                                p.algorithm)[0]

    def metadata(self) -> dict[str, str]:
        p = self.params
        tags = {"OBSCURANCE_PRODUCT": "sky", "OBSCURANCE_SKY_MODEL": p.model,
                "OBSCURANCE_DIRECTIONS": str(p.directions),
                "OBSCURANCE_RADIUS_M": f"{p.radius_m:.10g}",
                "OBSCURANCE_HORIZON_ALGORITHM": p.algorithm}
        if p.model == "clear":
            tags["OBSCURANCE_SUN"] = f"{p.sun[0]:g},{p.sun[1]:g}"
        return tags
