"""Synthetic landforms with known symmetry, for tests and figures (pure numpy).

Every generator returns a square float64 height array in metres; 10 m pixels are implied.
The radially symmetric ones (:func:`gaussian_hill`, :func:`crater`, :func:`cone`) are centred
on the pixel ``(n // 2, n // 2)``, so a ring of pixels at one distance from it sees the same
terrain in every direction, whatever the grid does.
"""

from __future__ import annotations

import numpy as np

#: Ground size of a pixel the generators assume, in metres.
PIXEL_M = 10.0


def _radius(n: int) -> np.ndarray:
    """Distance of each pixel centre from the centre pixel ``(n // 2, n // 2)``, in pixels."""
    offsets = np.arange(n, dtype=np.float64) - n // 2
    return np.hypot(offsets[:, None], offsets[None, :])


def gaussian_hill(n: int = 512, sigma_px: float = 50.0, height: float = 300.0) -> np.ndarray:
    """A round Gaussian hill, ``height * exp(-r² / (2 sigma²))``, r in pixels."""
    r = _radius(n)
    return height * np.exp(-0.5 * (r / sigma_px) ** 2)


def crater(n: int = 512, radius_px: float = 100.0, rim_height: float = 150.0,
           width_px: float = 20.0) -> np.ndarray:
    """A round crater: a Gaussian rim of ``rim_height`` and width ``width_px`` at
    ``radius_px`` from the centre, and a bowl inside dropping to ``-rim_height / 2`` at the
    centre (smoothly joined to the rim)."""
    r = _radius(n)
    rim = rim_height * np.exp(-0.5 * ((r - radius_px) / width_px) ** 2)
    inside = np.clip(1.0 - r / radius_px, 0.0, None)
    bowl = -0.5 * rim_height * inside ** 2 * (3.0 - 2.0 * inside)
    return rim + bowl


def cone(n: int = 512, radius_px: float = 100.0, height: float = 300.0) -> np.ndarray:
    """A right circular cone of ``height`` with its base of ``radius_px`` on flat ground
    (kinks at the apex and along the base circle)."""
    r = _radius(n)
    return height * np.clip(1.0 - r / radius_px, 0.0, None)


def inclined_valley(n: int = 512, angle_deg: float = 30.0, depth: float = 100.0,
                    width_px: float = 60.0, slope: float = 0.05) -> np.ndarray:
    """A straight valley with a Gaussian cross-section of ``depth`` and width ``width_px``
    through the centre, its axis at ``angle_deg`` (anticlockwise) to the grid's columns, on
    a plane falling along the axis by ``slope`` (metres per metre)."""
    offsets = np.arange(n, dtype=np.float64) - n // 2
    x = offsets[None, :]
    y = -offsets[:, None]  # rows run south: y grows north
    a = np.radians(angle_deg)
    along = x * np.cos(a) + y * np.sin(a)
    across = -x * np.sin(a) + y * np.cos(a)
    return (-depth * np.exp(-0.5 * (across / width_px) ** 2)
            - slope * PIXEL_M * along + slope * PIXEL_M * n / 2)
