"""Encoding W (or relief shading I) for output files, and the statistics of what is written.

``float32``
    The value itself, clipped to [0, 1]; nodata −9999.
``uint8``, relief shading
    ``1 + round(254 I)`` (1..255), 0 = nodata, like ``gdaldem hillshade``; the band's GDAL
    scale and offset (1/254, −1/254) give I back.
``uint8``, sky light S (``obscurance sky``): the *sky tone*
    S of real terrain lies mostly within a few percent of 1 (a flat open plain), below it
    where the sky is hidden, above it (a clear sky) on sun-facing slopes; like the obscurance
    tone, the byte is logarithmic in ``A = −ln S`` above a floor, on both sides of 1::

        g  = sign(A) min(1, ln(1 + |A| / A0) / ln(1 + A1 / A0)),  A0 = 0.002,  A1 = ln 2
        DN = 128 − round(127 g)            (S = 1 → 128; S ≤ 1/2 → 1; S ≥ 2 → 255)

    and back ``S = exp(−sign(128 − DN) A0 (exp(|128 − DN| / 127 · ln(1 + A1 / A0)) − 1))``,
    recorded in the metadata (``OBSCURANCE_VALUE_FROM_DN``); 0 = nodata.
    ``float32`` sky light
    is S itself, clipped to [0, :data:`SKY_MAX`] (sun-facing slopes under a clear sky exceed 1).
``uint8``, obscurance W: the *obscurance tone*
    One fixed mapping for every file (tiles of a batch agree pixel for pixel). W of real
    terrain lies mostly in 0.9–1 and what matters to the eye is the occlusion ``A = −ln W``
    over several orders of magnitude (a faint furrow, a gully, a canyon), so the byte is
    logarithmic in A above a floor and linear below it::

        t  = min(1, ln(1 + A / A0) / ln(1 + A1 / A0)),   A = −ln W,  A0 = 0.002,  A1 = 0.5
        DN = 255 − round(254 t)                          (W = 1 → 255; W ≤ e^−0.5 → 1)

    and back, exactly up to the rounding of DN::

        W = exp(−A0 (exp((255 − DN) / 254 · ln(1 + A1 / A0)) − 1))

    The formula is recorded in the band's metadata (``OBSCURANCE_W_FROM_DN``). On real DEMs of
    1 m lidar to 3" SRTM the default method's bytes span 100–160 DN between their 2nd and 98th
    percentiles, with well under 1 % of pixels at DN ≤ 2 (README, "Output").

:func:`encode_with_statistics` runs one compiled pass over a window (no temporaries) and also
returns the window's :class:`BandStatistics` (with a histogram, for the display range), so
that the worker that computed a window, not the single writer, pays for the statistics.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

NODATA = {"uint8": 0, "float32": -9999.0}
#: The obscurance tone's floor A0 and ceiling A1 of the occlusion A = −ln W.
TONE_FLOOR = 0.002
TONE_CEILING = 0.5
TONE_SPAN = math.log1p(TONE_CEILING / TONE_FLOOR)
#: Histogram bins of float32 outputs (values in [0, 1]).
FLOAT_BINS = 4097
#: Percentiles of the display range (QGIS's default cumulative count cut).
DISPLAY_PERCENTILES = (2.0, 98.0)
#: The display range leaves at most this share of the terrain's pixels at or below its
#: minimum (black in QGIS's min/max stretch), and as many at or above its maximum.
DISPLAY_CLIP_SHARE = 0.02
#: The terrain's pixels (not flat) must be at least this share of the valid ones for the
#: display range to be taken from them alone (else from all valid pixels).
MIN_TERRAIN_SHARE = 0.001
PRODUCTS = ("obscurance", "relief", "sky")
#: The largest S a sky output holds (the sky tone's top, 255, and float32's clip).
SKY_MAX = 2.0
#: The sky tone's floor and ceiling of |A|, A = -ln S.
SKY_TONE_FLOOR = 0.002
SKY_TONE_CEILING = math.log(SKY_MAX)
SKY_TONE_SPAN = math.log1p(SKY_TONE_CEILING / SKY_TONE_FLOOR)


def w_from_tone(dn: np.ndarray) -> np.ndarray:
    """W from obscurance-tone bytes (the inverse of the mapping; NaN where DN is 0)."""
    dn = np.asarray(dn, dtype=np.float64)
    t = (255.0 - dn) / 254.0
    w = np.exp(-TONE_FLOOR * np.expm1(t * TONE_SPAN))
    return np.where(dn == 0, np.nan, w)


def sky_tone(s: np.ndarray) -> np.ndarray:
    """The sky tone of S (uint8; 0 where NaN): see the module docstring."""
    s = np.asarray(s, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = -np.log(np.clip(s, 1e-300, None))
        g = np.sign(a) * np.minimum(1.0, np.log1p(np.abs(a) / SKY_TONE_FLOOR) / SKY_TONE_SPAN)
    dn = 128.0 - np.rint(127.0 * g)
    return np.where(np.isnan(s), 0, dn).astype(np.uint8)


def s_from_sky_tone(dn: np.ndarray) -> np.ndarray:
    """S from sky-tone bytes (the inverse up to the rounding; NaN where DN is 0)."""
    d = 128.0 - np.asarray(dn, dtype=np.float64)
    s = np.exp(-np.sign(d) * SKY_TONE_FLOOR * np.expm1(np.abs(d) / 127.0 * SKY_TONE_SPAN))
    return np.where(np.asarray(dn) == 0, np.nan, s)


def byte_encoding_tags(product: str) -> dict[str, str]:
    """Dataset metadata that documents how a byte output's DN encode the value."""
    if product == "sky":
        return {"OBSCURANCE_BYTE_ENCODING":
                f"sky tone: DN = 128 - round(127 g), g = sign(A) min(1, ln(1 + |A| / "
                f"{SKY_TONE_FLOOR:g}) / ln(1 + ln(2) / {SKY_TONE_FLOOR:g})), A = -ln S, "
                "0 = nodata",
                "OBSCURANCE_VALUE_FROM_DN":
                f"S = exp(-sign(128 - DN) * {SKY_TONE_FLOOR:g} * (exp(|128 - DN| / 127 * "
                f"ln(1 + ln(2) / {SKY_TONE_FLOOR:g})) - 1))"}
    if product == "relief":
        return {"OBSCURANCE_BYTE_ENCODING": "linear: DN = 1 + round(254 I), 0 = nodata",
                "OBSCURANCE_VALUE_FROM_DN": "I = (DN - 1) / 254"}
    return {"OBSCURANCE_BYTE_ENCODING":
            f"obscurance tone: DN = 255 - round(254 min(1, ln(1 + A / {TONE_FLOOR:g}) / "
            f"ln(1 + {TONE_CEILING:g} / {TONE_FLOOR:g}))), A = -ln W, 0 = nodata",
            "OBSCURANCE_W_FROM_DN":
            f"W = exp(-{TONE_FLOOR:g} * (exp((255 - DN) / 254 * ln(1 + {TONE_CEILING:g} / "
            f"{TONE_FLOOR:g})) - 1))"}


@dataclass
class BandStatistics:
    """Running statistics of encoded values (nodata excluded), mergeable across windows.

    ``histogram`` counts each byte value (uint8) or ``FLOAT_BINS`` bins over [0, 1]
    (float32); empty when unknown. ``terrain`` counts the same bins over the terrain's
    pixels only: not those whose height equals all eight neighbours' (flat water, constant
    areas), which would otherwise set the display range (see :meth:`display_range`).
    """

    count: int = 0
    total: float = 0.0
    total_sq: float = 0.0
    minimum: float = float("inf")
    maximum: float = float("-inf")
    cells: int = 0
    histogram: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    terrain: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    #: The value of a float histogram's last bin (its bins span [0, histogram_top]).
    histogram_top: float = 1.0

    def merge(self, other: BandStatistics) -> None:
        """Add another window's statistics."""
        self.count += other.count
        self.total += other.total
        self.total_sq += other.total_sq
        self.minimum = min(self.minimum, other.minimum)
        self.maximum = max(self.maximum, other.maximum)
        self.cells += other.cells
        if other.histogram.size:
            if self.histogram.size == 0:
                self.histogram = other.histogram.copy()
                self.histogram_top = other.histogram_top
            elif self.histogram.size == other.histogram.size:
                self.histogram = self.histogram + other.histogram
        if other.terrain.size:
            if self.terrain.size == 0:
                self.terrain = other.terrain.copy()
            elif self.terrain.size == other.terrain.size:
                self.terrain = self.terrain + other.terrain

    def add(self, values: np.ndarray, nodata: float) -> None:
        """Accumulate a window of encoded values (numpy; for values not from
        :func:`encode_with_statistics`)."""
        self.cells += values.size
        if values.dtype == np.uint8 and float(nodata).is_integer() and 0 <= nodata <= 255:
            # one histogram gives all of them, exactly (integer sums): a batch adds a small
            # window per tile, where the generic path's five passes cost more than the file
            counts = np.bincount(values.ravel(), minlength=256).astype(np.int64)
            counts[int(nodata)] = 0
            levels = np.flatnonzero(counts)
            if levels.size == 0:
                return
            values_at = np.arange(256, dtype=np.int64)
            self.merge(BandStatistics(int(counts.sum()), float(counts @ values_at),
                                      float(counts @ (values_at * values_at)),
                                      float(levels[0]), float(levels[-1]), 0, counts))
            return
        data = values[values != nodata]
        if data.size == 0:
            return
        d = data.astype(np.float64)
        histogram = (np.bincount(data.ravel(), minlength=256).astype(np.int64)
                     if values.dtype == np.uint8 else np.zeros(0, dtype=np.int64))
        self.merge(BandStatistics(d.size, float(d.sum()), float(np.square(d).sum()),
                                  float(d.min()), float(d.max()), 0, histogram))

    def percentile(self, q: float) -> float | None:
        """The ``q``-th percentile of the values, from the histogram (None when unknown)."""
        counts = self.histogram
        if counts.size == 0 or self.count == 0:
            return None
        valid = counts.copy()
        levels = (np.arange(valid.size, dtype=np.float64) if valid.size == 256
                  else np.linspace(0.0, self.histogram_top, valid.size))
        if valid.size == 256:
            valid[0] = 0  # nodata
        cumulative = np.cumsum(valid)
        if cumulative[-1] == 0:
            return None
        index = int(np.searchsorted(cumulative, q / 100.0 * cumulative[-1], side="left"))
        return float(levels[min(index, valid.size - 1)])

    def clipped_share(self) -> float:
        """The share of the valid values at the top of the scale (255, or 1.0): relief shading
        of 1 or more, clipped to white."""
        counts = self.histogram
        if counts.size == 0 or self.count == 0:
            return 0.0
        return float(counts[-1]) / float(self.count)

    def display_range(self) -> tuple[float, float] | None:
        """The stretch a viewer should use (None when unknown): from the terrain's pixels
        (:attr:`terrain`) when there are enough of them, else from all valid pixels; at most
        :data:`DISPLAY_CLIP_SHARE` of those pixels lie at or below its minimum (black in
        QGIS's min/max stretch), and as many at or above its maximum (QGIS's 2-98 % cut,
        bounded so that a heavy bin at the cut does not turn black as a whole)."""
        if self.histogram.size == 0 or self.count == 0:
            return None
        counts = self.histogram
        if self.terrain.size == self.histogram.size and \
                self.terrain.sum() >= max(1.0, MIN_TERRAIN_SHARE * self.count):
            counts = self.terrain
        shown = clipped_range(counts, DISPLAY_CLIP_SHARE)
        if shown is None:
            return None
        if counts.size != 256 and self.histogram_top != 1.0:  # float bins span [0, top]
            shown = (shown[0] * self.histogram_top, shown[1] * self.histogram_top)
        return shown if shown[1] > shown[0] else (self.minimum, self.maximum)

    def tags(self) -> dict[str, str]:
        """GDAL's STATISTICS_* band metadata (what QGIS reads to stretch a band), and the
        display range (2–98 %) as ``OBSCURANCE_DISPLAY_MIN``/``MAX``."""
        if self.count == 0:
            return {}
        mean = self.total / self.count
        var = max(self.total_sq / self.count - mean * mean, 0.0)
        tags = {
            "STATISTICS_MINIMUM": f"{self.minimum:.10g}",
            "STATISTICS_MAXIMUM": f"{self.maximum:.10g}",
            "STATISTICS_MEAN": f"{mean:.10g}",
            "STATISTICS_STDDEV": f"{var ** 0.5:.10g}",
            "STATISTICS_VALID_PERCENT": f"{100.0 * self.count / max(self.cells, 1):.6g}",
        }
        shown = self.display_range()
        if shown is not None:
            tags["OBSCURANCE_DISPLAY_MIN"] = f"{shown[0]:.10g}"
            tags["OBSCURANCE_DISPLAY_MAX"] = f"{shown[1]:.10g}"
        return tags


def clipped_range(counts: np.ndarray, share: float) -> tuple[float, float] | None:
    """(low, high) of a histogram of byte values (256 bins, 0 = nodata, not counted) or of
    :data:`FLOAT_BINS` bins over [0, 1]: the highest ``low`` with at most ``share`` of the
    values at or below it, the lowest ``high`` with at most ``share`` at or above it."""
    values = np.asarray(counts, dtype=np.float64).copy()
    byte = values.size == 256
    if byte:
        values[0] = 0.0
    total = values.sum()
    if total <= 0:
        return None
    limit = share * total
    below = np.flatnonzero(np.cumsum(values) <= limit)
    above = np.flatnonzero(np.cumsum(values[::-1])[::-1] <= limit)
    lowest = int(below[-1]) if below.size else -1
    highest = int(above[0]) if above.size else values.size
    if byte:
        return float(max(lowest, 0)), float(min(highest, 255))
    top = values.size - 1
    return (min(max((lowest + 0.5) / top, 0.0), 1.0),
            min(max((highest - 0.5) / top, 0.0), 1.0))


@functools.lru_cache(maxsize=1)
def tone_lookup_table() -> tuple[np.ndarray, np.ndarray]:
    """The obscurance tone per bucket of the occlusion A (built once per process; see
    :func:`obscurance._encoding_kernels.tone_table`): the encoder takes one logarithm a pixel
    and looks the tone up instead of taking a second one, with the same bytes."""
    from ._encoding_kernels import tone_table

    return tone_table(TONE_FLOOR, TONE_SPAN)


def encode_with_statistics(w: np.ndarray, dtype: str, product: str = "obscurance",
                           dem: np.ndarray | None = None, dem_origin: tuple[int, int] = (0, 0)
                           ) -> tuple[np.ndarray, BandStatistics]:
    """Encode W (or relief I) (float32, NaN = nodata) as ``uint8`` or ``float32`` values.

    Parameters
    ----------
    w : ndarray
        Values in [0, 1] (values outside are clipped); NaN where there is no data.
    dtype : {"uint8", "float32"}
    product : {"obscurance", "relief", "sky"}
        Bytes of obscurance take the obscurance tone, bytes of relief the linear mapping,
        bytes of sky light the sky tone (see the module docstring).
    dem : ndarray, optional
        The heights W was computed from (NaN = nodata), whose pixel ``dem_origin`` is
        ``w``'s pixel (0, 0): the statistics then also count the terrain's pixels alone
        (:attr:`BandStatistics.terrain`, for the display range).
    dem_origin : (int, int)

    Returns
    -------
    values : ndarray of ``dtype``, same shape
    statistics : BandStatistics
        Of ``values``, nodata excluded.
    """
    from ._encoding_kernels import to_byte, to_float, to_tone_byte

    if product not in PRODUCTS:
        raise ValueError(f"unknown product {product!r}")
    w = np.ascontiguousarray(w, dtype=np.float32)
    top = 1.0
    if product == "sky" and dtype == "float32":  # S / SKY_MAX: exact (a power of two)
        w = w * np.float32(1.0 / SKY_MAX)
        top = SKY_MAX
    flat = w.reshape(1, -1) if w.ndim != 2 else w
    if dtype == "uint8":
        out = np.empty(flat.shape, dtype=np.uint8)
        histogram = np.zeros(256, dtype=np.int64)
        if product == "sky":
            out[...] = sky_tone(flat)
            histogram += np.bincount(out.ravel(), minlength=256)
        elif product == "relief":
            to_byte(flat, out, histogram)
        else:
            codes, steps = tone_lookup_table()
            to_tone_byte(flat, codes, steps, out, histogram, TONE_FLOOR, TONE_SPAN)
        codes = np.nonzero(histogram[1:])[0] + 1
        level = np.arange(256, dtype=np.float64)
        stats = BandStatistics(int(histogram[1:].sum()), float((histogram * level).sum()),
                               float((histogram * level * level).sum()),
                               float(codes[0]) if codes.size else float("inf"),
                               float(codes[-1]) if codes.size else float("-inf"), w.size,
                               histogram)
    elif dtype == "float32":
        out = np.empty(flat.shape, dtype=np.float32)
        sums = np.array([0.0, 0.0, 0.0, np.inf, -np.inf])
        histogram = np.zeros(FLOAT_BINS, dtype=np.int64)
        to_float(flat, out, np.float32(NODATA["float32"]), sums, histogram)
        if top != 1.0:  # back to S (exact: a power of two)
            valid = out != np.float32(NODATA["float32"])
            out[valid] *= np.float32(top)
            sums *= np.array([1.0, top, top * top, top, top])
        stats = BandStatistics(int(sums[0]), float(sums[1]), float(sums[2]), float(sums[3]),
                               float(sums[4]), w.size, histogram, histogram_top=top)
    else:
        raise ValueError(f"unknown output dtype {dtype!r}")
    if dem is not None and w.ndim == 2:
        from ._encoding_kernels import terrain_counts_byte, terrain_counts_float

        terrain = np.zeros(stats.histogram.size, dtype=np.int64)
        heights = np.asarray(dem, dtype=np.float32)
        r0, c0 = (int(v) for v in dem_origin)
        if dtype == "uint8":
            terrain_counts_byte(out, heights, r0, c0, terrain)
        else:
            # binned over [0, 1] as the histogram: S of a sky output over its histogram_top
            scaled = out if top == 1.0 else out / np.float32(top)
            terrain_counts_float(scaled, np.float32(NODATA["float32"] / top), heights, r0, c0,
                                 terrain)
        stats.terrain = terrain
    return out.reshape(w.shape), stats
