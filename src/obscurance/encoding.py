"""Encoding W for output files: byte like ``gdaldem hillshade``, or float32.

* ``uint8``: ``1 + round(254 W)`` (1..255), 0 = nodata.
* ``float32``: W in [0, 1], nodata -9999.

One compiled pass over the window (no temporaries); NaN marks nodata on input.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

NODATA = {"uint8": 0, "float32": -9999.0}


@njit(cache=True, nogil=True)
def _to_byte(w, out):
    rows, cols = w.shape
    for r in range(rows):
        for c in range(cols):
            v = w[r, c]
            if math.isnan(v):
                out[r, c] = 0
            else:
                v = min(max(v, 0.0), 1.0)
                out[r, c] = np.uint8(1 + np.rint(v * np.float32(254.0)))


@njit(cache=True, nogil=True)
def _to_float(w, out, nodata):
    rows, cols = w.shape
    for r in range(rows):
        for c in range(cols):
            v = w[r, c]
            out[r, c] = nodata if math.isnan(v) else min(max(v, np.float32(0.0)), np.float32(1.0))


def encode(w: np.ndarray, dtype: str) -> np.ndarray:
    """Encode W (float32, NaN = nodata) as ``uint8`` or ``float32`` output values.

    Parameters
    ----------
    w : ndarray
        W in [0, 1] (values outside are clipped); NaN where there is no data.
    dtype : {"uint8", "float32"}

    Returns
    -------
    ndarray of ``dtype``, same shape.
    """
    w = np.ascontiguousarray(w, dtype=np.float32)
    flat = w.reshape(1, -1) if w.ndim != 2 else w
    if dtype == "uint8":
        out = np.empty(flat.shape, dtype=np.uint8)
        _to_byte(flat, out)
    elif dtype == "float32":
        out = np.empty(flat.shape, dtype=np.float32)
        _to_float(flat, out, np.float32(NODATA["float32"]))
    else:
        raise ValueError(f"unknown output dtype {dtype!r}")
    return out.reshape(w.shape)
