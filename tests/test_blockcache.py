"""The shared cache of decoded blocks: same data as direct reads, each block decoded once."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from rasterio.windows import Window

from obscurance.io.blockcache import BlockCache, cache_unit

from conftest import cache_for_raster

RASTER = np.arange(50 * 70, dtype=np.float32).reshape(50, 70)


class Decoder:
    def __init__(self, fail_first: bool = False, delay: float = 0.0):
        self.calls = 0
        self.fail_first = fail_first
        self.delay = delay  # seconds per decode, like GDAL releasing the GIL while it inflates
        self.lock = threading.Lock()

    def __call__(self, window: Window):
        with self.lock:
            self.calls += 1
            fail = self.fail_first and self.calls == 1
        if fail:
            raise OSError("unreadable block")
        time.sleep(self.delay)
        r, c = int(window.row_off), int(window.col_off)
        values = RASTER[r:r + int(window.height), c:c + int(window.width)].copy()
        return values, values % 7 != 0


WINDOWS = [Window(c, r, 23, 19) for r in range(0, 50, 17) for c in range(0, 70, 21)]


def clipped(window: Window) -> Window:
    return window.intersection(Window(0, 0, 70, 50))


def test_cache_unit_covers_whole_blocks():
    assert cache_unit((512, 512), 8192, 8192) == (512, 512)
    assert cache_unit((1, 8192), 8192, 8192) == (8, 8192)  # strips: 64K pixels at once
    assert cache_unit((256, 256), 8192, 8192) == (256, 256)
    assert cache_unit((16, 100), 100, 40) == (40, 100)  # never beyond the raster
    assert cache_unit((0, 0), 10, 10) == (10, 10)
    assert cache_unit((0, 0), 9000, 9000) == (512, 512)  # unknown
    assert cache_unit((9000, 9000), 9000, 9000) == (512, 512)  # one huge strip: not whole


@pytest.mark.parametrize("jobs", [1, 4])
def test_reads_equal_direct_reads_and_decode_each_unit_once(jobs):
    """With 4 threads, decoding takes long enough (and releases the GIL) that neighbouring
    windows ask for a unit while another thread is still decoding it, on any number of
    cores. Catches: a reader decoding a unit again instead of waiting for the one in
    flight, a unit released while another thread still needs it."""
    windows = [clipped(w) for w in WINDOWS]
    cache = cache_for_raster((10, 16), 70, 50, windows, max_bytes=10**9)
    decode = Decoder(delay=0.02 if jobs > 1 else 0.0)
    with ThreadPoolExecutor(jobs) as pool:
        results = list(pool.map(lambda w: cache.read(0, w, decode), windows))
    for window, (values, valid) in zip(windows, results):
        expected, expected_valid = Decoder()(window)
        assert np.array_equal(values, expected) and np.array_equal(valid, expected_valid)
    assert decode.calls == cache.decoded == 5 * 5  # every unit once
    assert cache.nbytes == 0  # all released after their last planned read


def test_budget_bounds_the_cache_and_costs_only_decoding_again():
    windows = [clipped(w) for w in WINDOWS]
    unit_bytes = 10 * 16 * 5
    cache = cache_for_raster((10, 16), 70, 50, windows, max_bytes=2 * unit_bytes)
    decode = Decoder()
    peak = 0
    for window in windows:
        values, _ = cache.read(0, window, decode)
        peak = max(peak, cache.nbytes)
        assert np.array_equal(values, Decoder()(window)[0])
    assert peak <= 2 * unit_bytes
    assert decode.calls > 25


def test_unplanned_reads_are_served_and_not_kept():
    cache = cache_for_raster((10, 16), 70, 50, [], max_bytes=10**9)
    values, _ = cache.read(0, Window(5, 5, 30, 30), Decoder())
    assert np.array_equal(values, RASTER[5:35, 5:35])
    assert cache.nbytes == 0


def test_a_failed_decode_is_raised_and_not_cached():
    window = Window(0, 0, 10, 10)
    cache = cache_for_raster((10, 16), 70, 50, [window, window], max_bytes=10**9)
    decode = Decoder(fail_first=True)
    with pytest.raises(OSError, match="unreadable"):
        cache.read(0, window, decode)
    values, _ = cache.read(0, window, decode)
    assert np.array_equal(values, RASTER[:10, :10])


def test_several_rasters_share_one_budget_and_plan():
    cache = BlockCache(max_bytes=10**9)
    cache.add_raster("a", (10, 16), 70, 50)
    cache.add_raster("b", (25, 25), 30, 30)
    reads = [[("a", Window(0, 0, 20, 20)), ("b", Window(0, 0, 30, 30))],
             [("b", Window(20, 20, 10, 10))], [("a", Window(10, 10, 20, 20))]]
    cache.plan(reads)
    decode_a, decode_b = Decoder(), Decoder()
    for parts in reads:
        for raster, window in parts:
            values, _ = cache.read(raster, window, decode_a if raster == "a" else decode_b)
            assert np.array_equal(values, Decoder()(window)[0])
    assert decode_a.calls == 6 and decode_b.calls == 4  # each unit of each raster once
    assert cache.nbytes == 0
