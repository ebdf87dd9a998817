"""Encoding W for output files, and the statistics of what is written.

* ``uint8``: ``1 + round(254 W)`` (1..255), 0 = nodata, like ``gdaldem hillshade``.
* ``float32``: W in [0, 1], nodata -9999.

:func:`encode_with_statistics` runs one compiled pass over a window (no temporaries) and also
returns the window's :class:`BandStatistics`, so that the worker that computed a window, not
the single writer, pays for the statistics; the writer only merges them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NODATA = {"uint8": 0, "float32": -9999.0}


@dataclass
class BandStatistics:
    """Running statistics of encoded values (nodata excluded), mergeable across windows."""

    count: int = 0
    total: float = 0.0
    total_sq: float = 0.0
    minimum: float = float("inf")
    maximum: float = float("-inf")
    cells: int = 0

    def merge(self, other: BandStatistics) -> None:
        """Add another window's statistics."""
        self.count += other.count
        self.total += other.total
        self.total_sq += other.total_sq
        self.minimum = min(self.minimum, other.minimum)
        self.maximum = max(self.maximum, other.maximum)
        self.cells += other.cells

    def add(self, values: np.ndarray, nodata: float) -> None:
        """Accumulate a window of encoded values (numpy; for values not from :func:`encode`)."""
        self.cells += values.size
        data = values[values != nodata]
        if data.size == 0:
            return
        d = data.astype(np.float64)
        self.merge(BandStatistics(d.size, float(d.sum()), float(np.square(d).sum()),
                                  float(d.min()), float(d.max()), 0))

    def tags(self) -> dict[str, str]:
        """GDAL's STATISTICS_* band metadata (what QGIS reads to stretch a band)."""
        if self.count == 0:
            return {}
        mean = self.total / self.count
        var = max(self.total_sq / self.count - mean * mean, 0.0)
        return {
            "STATISTICS_MINIMUM": f"{self.minimum:.10g}",
            "STATISTICS_MAXIMUM": f"{self.maximum:.10g}",
            "STATISTICS_MEAN": f"{mean:.10g}",
            "STATISTICS_STDDEV": f"{var ** 0.5:.10g}",
            "STATISTICS_VALID_PERCENT": f"{100.0 * self.count / max(self.cells, 1):.6g}",
        }


def encode_with_statistics(w: np.ndarray, dtype: str) -> tuple[np.ndarray, BandStatistics]:
    """Encode W (float32, NaN = nodata) as ``uint8`` or ``float32`` output values.

    Parameters
    ----------
    w : ndarray
        W in [0, 1] (values outside are clipped); NaN where there is no data.
    dtype : {"uint8", "float32"}

    Returns
    -------
    values : ndarray of ``dtype``, same shape
    statistics : BandStatistics
        Of ``values``, nodata excluded.
    """
    from ._encoding_kernels import to_byte, to_float

    w = np.ascontiguousarray(w, dtype=np.float32)
    flat = w.reshape(1, -1) if w.ndim != 2 else w
    if dtype == "uint8":
        out = np.empty(flat.shape, dtype=np.uint8)
        histogram = np.zeros(256, dtype=np.int64)
        to_byte(flat, out, histogram)
        codes = np.nonzero(histogram[1:])[0] + 1
        level = np.arange(256, dtype=np.float64)
        stats = BandStatistics(int(histogram[1:].sum()), float((histogram * level).sum()),
                               float((histogram * level * level).sum()),
                               float(codes[0]) if codes.size else float("inf"),
                               float(codes[-1]) if codes.size else float("-inf"), w.size)
    elif dtype == "float32":
        out = np.empty(flat.shape, dtype=np.float32)
        sums = np.array([0.0, 0.0, 0.0, np.inf, -np.inf])
        to_float(flat, out, np.float32(NODATA["float32"]), sums)
        stats = BandStatistics(int(sums[0]), float(sums[1]), float(sums[2]), float(sums[3]),
                               float(sums[4]), w.size)
    else:
        raise ValueError(f"unknown output dtype {dtype!r}")
    return out.reshape(w.shape), stats


def encode(w: np.ndarray, dtype: str) -> np.ndarray:
    """Encode W for output; see :func:`encode_with_statistics`."""
    return encode_with_statistics(w, dtype)[0]
