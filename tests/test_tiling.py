"""Window arithmetic."""

from __future__ import annotations

import numpy as np
import pytest
from rasterio.transform import from_origin
from rasterio.windows import Window

from obscurance.engine.tiling import (block_size_for, crop_slices, global_origin, output_windows,
                                      read_window)


def test_output_windows_cover_exactly_once():
    cover = np.zeros((1001, 777), int)
    for w in output_windows(777, 1001, 256):
        cover[w.toslices()] += 1
    assert (cover == 1).all()


def test_read_window_snaps_to_lattice():
    w = read_window(Window(100, 50, 30, 20), halo=(24, 24), lattice=(8, 8), origin=(3, 5))
    assert (w.col_off + 5) % 8 == 0 and (w.row_off + 3) % 8 == 0
    assert (w.col_off + w.width + 5) % 8 == 0 and (w.row_off + w.height + 3) % 8 == 0
    assert w.col_off <= 100 - 24 and w.col_off + w.width >= 130 + 24
    assert w.row_off <= 50 - 24 and w.row_off + w.height >= 70 + 24


def test_read_window_without_lattice_is_plain_halo():
    w = read_window(Window(0, 0, 10, 10), halo=(3, 4), lattice=(1, 1), origin=(0, 0))
    assert w == Window(-3, -4, 16, 18)


def test_global_origin_shared_by_adjacent_grids():
    a = global_origin(from_origin(500000.0, 5200000.0, 10, 10))
    b = global_origin(from_origin(500000.0 + 2570, 5200000.0 - 1230, 10, 10))
    assert (b[0] - a[0], b[1] - a[1]) == (123, 257)
    # SRTM-like half-pixel origins are stable too.
    step = 1 / 1200
    c = global_origin(from_origin(-72 - step / 2, 45 + step / 2, step, step))
    d = global_origin(from_origin(-71 - step / 2, 45 + step / 2, step, step))
    assert d[1] - c[1] == 1200 and d[0] == c[0]


def test_crop_slices():
    assert crop_slices(Window(10, 20, 5, 6), Window(4, 8, 100, 100)) == (slice(12, 18), slice(6, 11))


@pytest.mark.parametrize("memory_mb", [8, 64, 100, 512, 2048, 65536])
@pytest.mark.parametrize("bytes_per_pixel", [24.0, 96.0])
@pytest.mark.parametrize("halo", [(0, 0), (96, 96), (30, 200)])
@pytest.mark.parametrize("workers", [1, 2, 7])
@pytest.mark.parametrize("multiple", [256, 512])
def test_block_size_for_is_the_largest_that_fits_the_budget(memory_mb, bytes_per_pixel, halo,
                                                             workers, multiple):
    """``workers`` windows of (block + 2 halo)^2 pixels fit in the memory; one step larger
    would not (or the cap is reached); the floor applies only when nothing larger fits.

    Catches: the budget not divided among the workers, the halo left out or counted once,
    rounding up instead of down, the cap or the floor ignored, bytes per pixel ignored.
    """
    memory = memory_mb * 2 ** 20
    largest = 8192
    block = block_size_for(memory, bytes_per_pixel, halo, workers, multiple, largest)

    def working_set(edge: int) -> float:
        return workers * (edge + 2 * max(halo)) ** 2 * bytes_per_pixel

    assert block % multiple == 0 and multiple <= block <= largest
    if block > multiple:
        assert working_set(block) <= memory
    if block < largest:
        assert working_set(block + multiple) > memory


def test_block_size_for_known_values():
    """Worked by hand. Catches a formula that is self-consistent but wrong (e.g. the
    square root of the whole budget rather than of the per-worker share)."""
    # 512 MiB over 2 workers at 96 B/px: sqrt(2^28 / 96) = 1672 px; minus 2 x 96 = 1480 -> 1024
    assert block_size_for(512 * 2 ** 20, 96, (96, 96), 2) == 1024
    assert block_size_for(512 * 2 ** 20, 96, (96, 96), 1) == 2048    # 2365 - 192 = 2173
    assert block_size_for(512 * 2 ** 20, 24, (0, 0), 1) == 4608      # sqrt(2^29 / 24) = 4729
    assert block_size_for(1, 96, (96, 96), 2) == 512                 # the floor
    assert block_size_for(2 ** 50, 1, (0, 0), 1) == 8192             # the cap


def test_output_windows_in_stripes_cover_the_raster_once():
    from obscurance.engine.tiling import output_windows

    for width, height, block, stripe in [(100, 70, 16, 32), (100, 70, 16, None), (30, 9, 7, 14),
                                         (100, 70, 16, 400)]:
        seen = np.zeros((height, width), dtype=int)
        windows = list(output_windows(width, height, block, stripe))
        for w in windows:
            assert w.width <= block and w.height <= block
            seen[int(w.row_off):int(w.row_off + w.height),
                 int(w.col_off):int(w.col_off + w.width)] += 1
        assert (seen == 1).all()
    first = list(output_windows(100, 70, 16, 32))[:3]
    assert [(int(w.col_off), int(w.row_off)) for w in first] == [(0, 0), (16, 0), (0, 16)]
