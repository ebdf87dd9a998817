"""Encoding W for output files: byte like ``gdaldem hillshade``, or float32.

* ``uint8``: ``1 + round(254 W)`` (1..255), 0 = nodata.
* ``float32``: W in [0, 1], nodata -9999.

One compiled pass over the window (no temporaries); NaN marks nodata on input.
"""

from __future__ import annotations

import numpy as np

NODATA = {"uint8": 0, "float32": -9999.0}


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
    from ._encoding_kernels import to_byte, to_float

    w = np.ascontiguousarray(w, dtype=np.float32)
    flat = w.reshape(1, -1) if w.ndim != 2 else w
    if dtype == "uint8":
        out = np.empty(flat.shape, dtype=np.uint8)
        to_byte(flat, out)
    elif dtype == "float32":
        out = np.empty(flat.shape, dtype=np.float32)
        to_float(flat, out, np.float32(NODATA["float32"]))
    else:
        raise ValueError(f"unknown output dtype {dtype!r}")
    return out.reshape(w.shape)
