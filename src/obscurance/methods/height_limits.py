"""Height limits stated by a band's statistics, and the check that a window's heights lie
within them: the default shadow length of relief shading is derived from those limits, and
is an upper bound of every shadow only if the heights really lie within them."""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["STATED_LIMITS_SLACK", "StaleStatisticsError", "check_heights",
           "stated_height_limits"]


#: Relative widening of stated height limits (statistics are written as decimal text).
STATED_LIMITS_SLACK = 1e-6


class StaleStatisticsError(InputError):
    """Heights beyond the band's statistics that gave the default shadow length."""


def stated_height_limits(low: float, high: float) -> tuple[float, float]:
    """``(low, high)`` as stated by a band's statistics, widened by
    :data:`STATED_LIMITS_SLACK` of their magnitude (the decimal text they are written as may
    round the float32 extremes inwards)."""
    slack = STATED_LIMITS_SLACK * max(1.0, abs(low), abs(high))
    return low - slack, high + slack


def check_heights(dem: np.ndarray, valid: np.ndarray, limits: tuple[float, float]) -> None:
    """Raise :class:`StaleStatisticsError` if a valid height of ``dem`` lies outside
    ``limits``.

    The default shadow length derived from the band's statistics is an upper bound of every
    shadow only if the heights lie within them; every pixel of the raster is the crop of one
    window, so checking each window's crop checks the raster.
    """
    if dem.size == 0 or not valid.any():
        return
    low = float(np.min(dem, where=valid, initial=np.inf))
    high = float(np.max(dem, where=valid, initial=-np.inf))
    if low < limits[0] or high > limits[1]:
        raise StaleStatisticsError(
            f"heights {low:g}..{high:g} lie outside the band's statistics "
            f"({limits[0]:g}..{limits[1]:g}) that gave the default shadow length: they are "
            "stale; recompute them (gdalinfo -stats) or give --shadow-length")
