"""Structured errors of the horizon method's fast far field (the default ``pyramid``
algorithm) against the exact march, the reference: on smooth synthetic landforms (512 x 512,
10 m pixels, the command line's defaults: 16 directions, radius 3 S, decay 1 / S, S = 32 px),
the byte output must agree to a DN or two, shade rings around a round landform as evenly as
the exact march does, and show no grid (a far field of cells anchored to the pixel grid drew
a checker of its cells: p99 |dDN| 4-8, a spectrum peaking at the cell periods)."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from landforms import cone, crater, gaussian_hill, inclined_valley
from shading_metrics import grid_peak_ratio, ring_spread

from obscurance.encoding import encode_with_statistics
from obscurance.methods.horizon import horizon_obscurance

from conftest import fractal_terrain

PIXEL_M, PIECE_PX = 10.0, 32
LANDFORMS = {"hill": gaussian_hill, "crater": crater, "cone": cone, "valley30": inclined_valley}


@functools.cache
def shaded(name: str, algorithm: str) -> np.ndarray:
    z = LANDFORMS[name]()
    piece = PIECE_PX * PIXEL_M
    return horizon_obscurance(z, np.ones(z.shape, bool), np.full(z.shape[0], PIXEL_M), PIXEL_M,
                              1.0, 3 * piece, 16, 1 / piece, algorithm=algorithm)


def tone(w: np.ndarray) -> np.ndarray:
    return encode_with_statistics(w, "uint8")[0].astype(np.int64)


@pytest.mark.parametrize("name", ["hill", "crater", "cone"])
def test_rings_shade_as_evenly_as_the_exact_march(name):
    """Along every ring around the centre from 12 px out, the byte output's spread (p98 -
    p2) is at most the exact march's + 2 DN (the anchored cells: up to 4, 5 and 7 DN more)."""
    fast = ring_spread(tone(shaded(name, "pyramid")))
    exact = ring_spread(tone(shaded(name, "exact")))
    assert np.all(fast <= exact + 2), (fast - exact).max()


@pytest.mark.parametrize("name", ["hill", "crater", "cone", "valley30"])
def test_bytes_agree_with_the_exact_march(name):
    """p99 of |DN - DN of the exact march| <= 2 (the anchored cells: 4, 8, 6 and 3; the
    sliding windows 10 an octave with the bands' decay at the windows' centres: 3 on the
    crater, whose bowl's bands are hit too near and whose walls, climbed obliquely, the
    windows' sides raise)."""
    ddn = np.abs(tone(shaded(name, "pyramid")) - tone(shaded(name, "exact")))
    assert np.percentile(ddn, 99) <= 2


@pytest.mark.parametrize("name", ["hill", "crater"])
def test_difference_has_no_peaks_at_the_cell_periods(name):
    """The spectrum of the difference (W, away from the edges) at the periods of the anchored
    cells' grid at this radius (its 8 and 16 px cells): the power at each period's harmonics
    at most 10 times that between them (the anchored cells: 7.6 and 616 on the hill, 488
    and 103 on the crater)."""
    diff = (shaded(name, "pyramid") - shaded(name, "exact"))[128:-128, 128:-128]
    for period in (8, 16):
        assert grid_peak_ratio(diff, period) <= 10.0, period


def test_metrics_see_a_grid():
    """The spectrum measure itself: a faint checker of 16 px cells on a smooth ramp stands
    out; the ramp alone does not."""
    i = np.arange(256)
    ramp = 1e-3 * np.add.outer(i, 2 * i) / 256.0
    checker = 1e-5 * (((i[:, None] // 8) + (i[None, :] // 8)) % 2)
    assert grid_peak_ratio(ramp + checker, 16) > 100.0
    assert grid_peak_ratio(ramp, 16) < 3.0
    rings = ring_spread(np.hypot(*np.meshgrid(i - 127.5, i - 127.5)))
    assert rings.max() <= 1.0  # a radial function: each ring holds values within a pixel


def test_far_field_is_shift_invariant():
    """No grid by construction: the terrain cut a few pixels later (the same origin)
    gives the same values bit for bit wherever the top and left edges are out of reach
    (cells anchored to the pixel grid see the cut terrain through other cells)."""
    z = fractal_terrain(300, 290, seed=5, relief=120.0)
    valid = np.ones(z.shape, bool)
    radius = 150.0  # far levels 1-3 (windows of up to 8 px; cells of up to 16 before)
    whole = horizon_obscurance(z, valid, np.ones(300), 1.0, 1.0, radius, 12, 1 / 32)
    m = 163  # beyond the radius, the windows' reach and the cut
    for dr, dc in ((1, 0), (0, 3), (5, 6)):
        part = horizon_obscurance(z[dr:, dc:], valid[dr:, dc:], np.ones(300 - dr), 1.0, 1.0,
                                  radius, 12, 1 / 32)
        assert np.array_equal(part[m - dr:, m - dc:], whole[m:, m:]), (dr, dc)
