"""Synthetic landforms for artifact tests and figures: pure numpy, 10 m pixels implied.

Each function returns an ``n x n`` float64 array of heights in metres. The radially symmetric
ones (:func:`gaussian_hill`, :func:`crater`, :func:`cone`) are centred on the array's centre,
``((n - 1) / 2, (n - 1) / 2)`` in (row, column), so that they have the square grid's eight
symmetries and any ring around that centre should shade evenly;
:func:`inclined_valley` runs through the centre at an angle to the grid.
"""

from __future__ import annotations

import numpy as np


def _radius_px(n: int) -> np.ndarray:
    """Distance of every pixel from the array's centre, in pixels."""
    c = (n - 1) / 2.0
    i = np.arange(n, dtype=np.float64) - c
    return np.hypot(i[:, None], i[None, :])


def gaussian_hill(n: int = 512, sigma_px: float = 50.0, height: float = 300.0) -> np.ndarray:
    """A round Gaussian hill: ``height * exp(-r**2 / (2 sigma**2))``, r from the centre."""
    r = _radius_px(n)
    return height * np.exp(-0.5 * (r / sigma_px) ** 2)


def crater(n: int = 512, radius_px: float = 100.0, rim_height: float = 150.0,
           width_px: float = 20.0) -> np.ndarray:
    """A round crater: a rim of Gaussian cross-section (``width_px`` its sigma) and
    ``rim_height`` high at ``radius_px`` from the centre, around a floor half as deep, which
    rises smoothly to the plain outside (level 0) across the rim."""
    r = _radius_px(n)
    u = (r - radius_px) / width_px
    rim = rim_height * np.exp(-0.5 * u * u)
    floor = -0.5 * rim_height * 0.5 * (1.0 - np.tanh(u))
    return rim + floor


def cone(n: int = 512, radius_px: float = 100.0, height: float = 300.0) -> np.ndarray:
    """A round cone: ``height`` at the centre falling linearly to 0 at ``radius_px``, flat
    beyond (a kinked apex and base)."""
    r = _radius_px(n)
    return height * np.clip(1.0 - r / radius_px, 0.0, None)


def inclined_valley(n: int = 512, angle_deg: float = 30.0, depth: float = 100.0,
                    width_px: float = 60.0, slope: float = 0.05) -> np.ndarray:
    """A straight valley through the centre whose axis is ``angle_deg`` anticlockwise from
    the columns' direction (east): a trough of Gaussian cross-section (``depth`` deep,
    ``width_px`` its sigma) on ground rising along the axis by ``slope`` (metres per metre,
    10 m pixels), so that contours cross the grid at that angle."""
    c = (n - 1) / 2.0
    i = np.arange(n, dtype=np.float64) - c
    east = i[None, :]
    north = -i[:, None]
    a = np.deg2rad(angle_deg)
    along = east * np.cos(a) + north * np.sin(a)
    across = -east * np.sin(a) + north * np.cos(a)
    return -depth * np.exp(-0.5 * (across / width_px) ** 2) + slope * 10.0 * along
