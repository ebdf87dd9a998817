"""Measures of structured errors in shading, for tests and benchmarks: pure numpy.

* :func:`ring_spread`: how unevenly a radially symmetric landform is shaded along rings
  around its centre (an isotropic method shades each ring evenly);
* :func:`grid_peak_ratio`: whether a difference image repeats with a given period (a grid of
  cells anchored to the pixel grid), from its 2-D power spectrum.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter


def ring_spread(dn: np.ndarray, r_min: float = 12.0, r_max: float | None = None,
                percentiles: tuple[float, float] = (2.0, 98.0)) -> np.ndarray:
    """Spread (p98 - p2, in the input's units) of ``dn`` along each ring around the centre.

    Rings are one pixel wide: ring ``m`` holds the pixels whose distance from the array's
    centre ``((rows - 1) / 2, (cols - 1) / 2)`` rounds to ``m``, for ``m`` from ``r_min`` to
    ``r_max`` (default: a sixteenth of the smaller side inside the array's inscribed circle).
    Returns one spread per ring (``np.max`` of it is the worst ring). NaN pixels are ignored.
    """
    dn = np.asarray(dn, dtype=np.float64)
    rows, cols = dn.shape
    if r_max is None:
        r_max = min(rows, cols) / 2.0 * (15.0 / 16.0)
    i = np.arange(rows) - (rows - 1) / 2.0
    j = np.arange(cols) - (cols - 1) / 2.0
    ring = np.rint(np.hypot(i[:, None], j[None, :])).astype(np.int64)
    out = []
    for m in range(int(np.ceil(r_min)), int(np.floor(r_max)) + 1):
        values = dn[(ring == m) & np.isfinite(dn)]
        lo, hi = np.percentile(values, percentiles)
        out.append(hi - lo)
    return np.array(out)


def grid_peak_ratio(diff: np.ndarray, period: int) -> float:
    """How strongly ``diff`` repeats with ``period`` pixels along rows or columns.

    The image is cropped (from its first row and column, keeping the phase of a grid
    anchored there) to a multiple of ``period``, high-passed (less a Gaussian blur of sigma
    ``period`` px) and Hann-windowed. In its power spectrum the
    period's harmonics lie on a lattice of spacing ``h = size / period`` bins; the power in a
    3 x 3 box around each harmonic is compared with the power in the same boxes halfway
    between harmonics (``h / 2`` bins off along each axis). Returned: the larger of that
    ratio over the harmonics on the two axes (stripes along rows or columns) and over all of
    them (a checker), ignoring the constant term. About 1 for a difference without that
    period (noise, smooth errors); a grid of cells of ``period`` pixels gives many times that.
    """
    d = np.asarray(diff, dtype=np.float64)
    d = np.where(np.isfinite(d), d, 0.0)
    rows = d.shape[0] // period * period
    cols = d.shape[1] // period * period
    if rows < 2 * period or cols < 2 * period or period < 2:
        raise ValueError("the image must span at least two periods each way, of 2 px or more")
    d = d[:rows, :cols]
    # without its smooth part (a Gaussian blur of sigma = period: its response is below 1 %
    # from half the period's frequency up, so the harmonics and the bins between them keep
    # their power alike): the ramps and bumps of a smooth difference leak into any bin
    d = d - gaussian_filter(d, sigma=period, mode="reflect")
    window = np.hanning(rows)[:, None] * np.hanning(cols)[None, :]
    power = np.abs(np.fft.fft2(d * window)) ** 2
    hr, hc = rows // period, cols // period

    def box(a: int, b: int) -> float:
        return float(sum(power[(a + i) % rows, (b + j) % cols]
                         for i in (-1, 0, 1) for j in (-1, 0, 1)))

    ratios = []
    for axes_only in (True, False):
        on = []
        beside = []
        for a in range(0, rows, hr):
            for b in range(0, cols, hc):
                if (a == 0 and b == 0) or (axes_only and a != 0 and b != 0):
                    continue
                on.append(box(a, b))
                beside += [box(a + hr // 2, b), box(a - hr // 2, b), box(a, b + hc // 2),
                           box(a, b - hc // 2)]
        background = float(np.mean(beside))
        ratios.append(float(np.mean(on)) / background if background > 0.0 else
                      (0.0 if float(np.mean(on)) <= 0.0 else float("inf")))
    return max(ratios)


def worst_grid_ratio(diff: np.ndarray, periods: tuple[int, ...] = (4, 8, 16, 32, 64, 128)
                     ) -> tuple[float, int]:
    """The largest :func:`grid_peak_ratio` of ``diff`` over ``periods`` (those the image
    spans twice), and its period."""
    best = (0.0, 0)
    for period in periods:
        if min(diff.shape) >= 2 * period:
            best = max(best, (grid_peak_ratio(diff, period), period))
    return best


def fold_zscore(diff: np.ndarray, period: int) -> float:
    """The largest |z-score| of ``diff``'s means over the ``period x period`` residue classes
    of (row, column), after the high-pass of :func:`grid_peak_ratio`: a pattern repeating
    with that period shifts the classes' means apart (many standard errors); without one
    they stay within a few standard errors of 0. The standard error assumes independent
    pixels, so a smooth residual inflates it a little."""
    d = np.asarray(diff, dtype=np.float64)
    d = np.where(np.isfinite(d), d, 0.0)
    h = d - gaussian_filter(d, sigma=period, mode="reflect")
    count = np.array([[h[u::period, v::period].size for v in range(period)]
                      for u in range(period)])
    means = np.array([[h[u::period, v::period].mean() for v in range(period)]
                      for u in range(period)])
    spread = h.std()
    return float(np.max(np.abs(means) * np.sqrt(count)) / spread) if spread > 0 else 0.0
