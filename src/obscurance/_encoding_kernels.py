"""Compiled (numba) kernels of :mod:`obscurance.encoding`: one pass, no temporaries,
statistics gathered on the way.

Kept apart so that importing the package (the writer process, the CLI) does not load numba.
"""

import math

import numpy as np
from ._jit import njit


@njit(cache=True, nogil=True)
def to_byte(w, out, histogram):
    """``1 + round(254 w)`` (0 where NaN) into ``out``; counts of each value into ``histogram``."""
    rows, cols = w.shape
    for r in range(rows):
        for c in range(cols):
            v = w[r, c]
            if math.isnan(v):
                code = 0
            else:
                v = min(max(v, 0.0), 1.0)
                code = np.uint8(1 + np.rint(v * np.float32(254.0)))
            out[r, c] = code
            histogram[code] += 1


@njit(cache=True, nogil=True)
def to_tone_byte(w, out, histogram, floor, span):
    """The obscurance tone: ``255 - round(254 t)``, ``t = min(1, ln(1 + A / floor) / span)``
    with ``A = -ln w`` (0 where NaN) into ``out``; counts of each value into ``histogram``."""
    rows, cols = w.shape
    for r in range(rows):
        for c in range(cols):
            v = np.float64(w[r, c])
            if math.isnan(v):
                code = 0
            elif v >= 1.0:
                code = 255
            elif v <= 0.0:
                code = 1
            else:
                t = min(math.log1p(-math.log(v) / floor) / span, 1.0)
                code = np.uint8(255 - np.rint(254.0 * t))
            out[r, c] = code
            histogram[code] += 1


@njit(cache=True, nogil=True)
def to_float(w, out, nodata, sums, histogram):
    """W clipped to [0, 1] (``nodata`` where NaN) into ``out``; ``sums`` gets count, sum,
    sum of squares, minimum and maximum of the valid values (float64), ``histogram`` the
    counts of ``floor(v * (bins - 1) + 0.5)``."""
    rows, cols = w.shape
    top = histogram.shape[0] - 1
    for r in range(rows):
        for c in range(cols):
            v = w[r, c]
            if math.isnan(v):
                out[r, c] = nodata
                continue
            v = min(max(v, np.float32(0.0)), np.float32(1.0))
            out[r, c] = v
            d = np.float64(v)
            sums[0] += 1.0
            sums[1] += d
            sums[2] += d * d
            sums[3] = min(sums[3], d)
            sums[4] = max(sums[4], d)
            histogram[int(d * top + 0.5)] += 1
