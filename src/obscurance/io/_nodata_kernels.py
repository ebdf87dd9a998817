"""Compiled (numba) kernel of the reader: validity and NaN for nodata, in one pass.

Kept apart so that describing inputs and planning a run do not load numba.
"""

import math

from .._jit import njit


@njit(cache=True, nogil=True)
def mask_nodata(data, has_nodata, nodata, ok):
    """Where ``data`` (float32) is finite and not ``nodata``: True in ``ok``; elsewhere False,
    and ``data`` set to NaN (in place)."""
    rows, cols = data.shape
    for r in range(rows):
        for c in range(cols):
            v = data[r, c]
            good = math.isfinite(v) and not (has_nodata and v == nodata)
            ok[r, c] = good
            if not good:
                data[r, c] = math.nan
