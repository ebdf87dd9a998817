"""Compiled (numba) kernels of :func:`obscurance.encoding.encode`: one pass, no temporaries.

Kept apart so that importing the package (the writer process, the CLI) does not load numba.
"""

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def to_byte(w, out):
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
def to_float(w, out, nodata):
    rows, cols = w.shape
    for r in range(rows):
        for c in range(cols):
            v = w[r, c]
            out[r, c] = nodata if math.isnan(v) else min(max(v, np.float32(0.0)), np.float32(1.0))
