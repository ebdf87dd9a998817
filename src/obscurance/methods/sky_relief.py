r"""What relief shading takes from the sky light: the ambient term lit by a sky model
(``relief --sky``) and soft cast shadows of a sun disc (``relief --sun-size``).

Sky-lit ambient term
--------------------
Today's relief is :math:`I = a\, W + k_D I_S` (:mod:`.relief`): the obscurance :math:`W`
lit by a uniform sky. With ``--sky MODEL`` the ambient term is lit by that sky instead:

.. math::

    I = a\, W\, \frac{S_{\mathrm{model}}}{S_{\mathrm{uniform}}} + k_D I_S,

:math:`S` the sky light of :mod:`.sky` (the same horizon for both). :math:`W` says how
occluded the ground is (near terrain weighs most, with the decay); the ratio says how bright
the sky it does see is compared with the uniform sky :math:`W` assumes: above 1 where the
visible sky is the bright part of it (the zenith of an overcast sky, the sun's side of a
clear one), below 1 where it is the dim part (the horizon's band, the far side from the sun).
A flat open plain has ratio 1, so ``--sky uniform`` is today's relief, and the direct light
:math:`I_S` is unchanged. The clear sky's sun is the first ``--light``.

Soft shadows
------------
With ``--shadows --sun-size D`` a light is a disc of angular diameter :math:`D` centred at
its altitude; its visibility is the fraction of the disc above the horizon in the light's
azimuth (the horizon taken level across the disc): with :math:`x = (\mathrm{alt} - h) /
(D/2)`, :math:`f = 1 - (\arccos x - x \sqrt{1 - x^2}) / \pi` for :math:`|x| < 1`, 1 above,
0 below. The horizon :math:`h` comes from the hard shadow's own sweep
(:func:`.relief.cast_shadows`, no grid, constant work per pixel) run at altitudes at most
:data:`DISC_STEP_DEG` apart from the disc's bottom to its top (:func:`disc_sweeps`): each gives how high the terrain reaches above
that ray, and the horizon is where that height crosses 0 (linear in the tangent between two
sweeps). A penumbra is as wide as the disc's angle seen from the ground, so it widens in
proportion to the distance from the casting ridge. ``D = 0`` is the hard shadow, bit for
bit.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any
from collections.abc import Callable

import numpy as np

from .sky import sky_illumination, sun_disc_fraction

__all__ = ["DISC_STEP_DEG", "DISC_SWEEPS", "disc_altitudes", "disc_sweeps", "disc_visibility", "sky_ratio", "soft_shadows"]

#: Widest altitude step (degrees) between two sweeps across a sun disc, and the fewest and
#: most sweeps: a 5 deg disc takes 18 (the horizon to ~0.03 of the disc's fraction).
DISC_STEP_DEG = 0.3
DISC_SWEEPS = (5, 33)


def disc_sweeps(sun_size_deg: float) -> int:
    """Sweeps across a disc of ``sun_size_deg``: at most :data:`DISC_STEP_DEG` apart."""
    low, high = DISC_SWEEPS
    return int(min(high, max(low, math.ceil(sun_size_deg / DISC_STEP_DEG) + 1)))


def sky_ratio(dem: np.ndarray, valid: np.ndarray, dx_m: np.ndarray, dy_m: float,
              z_to_m: float, radius_m: float, directions: int, model: str,
              sun: tuple[float, float], crop: tuple[slice, slice] | None = None,
              origin: tuple[int, int] = (0, 0), algorithm: str = "pyramid") -> np.ndarray:
    """:math:`S_{model} / S_{uniform}` on ``dem[crop]`` (float64; 1 where both are 0, NaN at
    nodata): the factor of the ambient term under the sky ``model``."""
    s = sky_illumination(dem, valid, dx_m, dy_m, z_to_m, radius_m, directions,
                         (model, "uniform"), sun, crop, origin, algorithm)
    lit, uniform = s[0].astype(np.float64), s[1].astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(uniform > 0.0, lit / uniform, np.where(np.isnan(uniform), np.nan, 1.0))


def disc_altitudes(altitude_deg: float, sun_size_deg: float, sweeps: int) -> np.ndarray:
    """The altitudes (degrees) of the sweeps across a disc: its bottom to its top, evenly."""
    radius = sun_size_deg / 2.0
    return np.clip(np.linspace(altitude_deg - radius, altitude_deg + radius, sweeps),
                   -89.0, 89.9)


def disc_visibility(margin_of: Callable[[float], np.ndarray], altitude_deg: float,
                    sun_size_deg: float, sweeps: int | None = None) -> np.ndarray:
    """The visible fraction of a disc of ``sun_size_deg`` centred at ``altitude_deg``.

    Parameters
    ----------
    margin_of : callable
        ``margin_of(altitude)``: how high the terrain reaches above the ray towards the light
        at that altitude (metres; -inf: nowhere), per pixel (the hard shadow's sweep, see
        :func:`.relief.cast_shadows`); it falls as the altitude rises.
    altitude_deg, sun_size_deg : float
    sweeps : int, optional
        Default :func:`disc_sweeps`. Altitudes swept from the disc's bottom to its top; the horizon is where the margin
        crosses 0, linear in ``tan(altitude)`` between two sweeps.

    Returns
    -------
    ndarray of float64: 1 where the whole disc is above the horizon, 0 where none of it is.
    """
    alts = disc_altitudes(altitude_deg, sun_size_deg, sweeps or disc_sweeps(sun_size_deg))
    tans = np.tan(np.radians(alts))
    # sweep by sweep, two margins at a time: where the disc's bottom is lit, all of it is
    # (tan h = -inf); else the horizon is where the margin first falls to 0 or below
    prev = margin_of(float(alts[0]))
    tan_h = np.full(prev.shape, -np.inf)
    decided = ~(prev > 0.0)
    for j in range(1, len(alts)):
        cur = margin_of(float(alts[j]))
        newly = ~decided & ~(cur > 0.0)
        above, below = prev[newly], cur[newly]
        with np.errstate(invalid="ignore", divide="ignore"):
            share = np.clip(np.where(np.isfinite(below), above / (above - below), 0.0), 0, 1)
        tan_h[newly] = tans[j - 1] + (tans[j] - tans[j - 1]) * share
        decided |= newly
        prev = cur
    tan_h[~decided] = np.inf  # shadowed at the disc's top: none of it is seen
    return sun_disc_fraction(tan_h, altitude_deg, sun_size_deg)


def soft_shadows(cast_shadows: Callable[..., np.ndarray], z_m: np.ndarray, dx_m: np.ndarray,
                 dy_m: float, lights: tuple[Any, ...], sun_size_deg: float, length_m: float,
                 crop: tuple[slice, slice] | None, origin: tuple[int, int],
                 dx_ref_m: float) -> np.ndarray:
    """:func:`disc_visibility` of each light (``(len(lights), *z_m[crop].shape)``), its
    margins from ``cast_shadows`` (:func:`.relief.cast_shadows`, passed in) with the
    arguments of a hard shadow."""
    rows, cols = z_m.shape
    (r0, r1, _), (c0, c1, _) = ((crop[0].indices(rows), crop[1].indices(cols)) if crop
                                else ((0, rows, 1), (0, cols, 1)))
    shape = (max(r1 - r0, 0), max(c1 - c0, 0))

    def margins(light: Any) -> Callable[[float], np.ndarray]:
        def margin(altitude: float) -> np.ndarray:
            m = np.full(shape, -np.inf)
            cast_shadows(z_m, dx_m, dy_m, replace(light, altitude=altitude), length_m, crop,
                         origin, dx_ref_m, m)
            return m
        return margin

    return np.stack([disc_visibility(margins(x), x.altitude, sun_size_deg) for x in lights])
