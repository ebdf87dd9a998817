"""The default shadow length: from an exact elevation range (every pixel read), or from the
band's exact statistics, checked against every window's heights."""

from __future__ import annotations

import numpy as np
import pytest
import rasterio

from conftest import fractal_terrain, read, write_dem
from obscurance.api import WriteOptions, relief_file
from obscurance.errors import InputError, ObscuranceError
from obscurance.io.mosaic import elevation_limits
from obscurance.params import ReliefOptions
from obscurance.io.reading import describe_dem, elevation_bounds, statistics_bounds


def _with_statistics(path, low: float, high: float, approximate: bool = False) -> None:
    with rasterio.open(path, "r+") as dst:
        tags = {"STATISTICS_MINIMUM": f"{low:.10g}", "STATISTICS_MAXIMUM": f"{high:.10g}"}
        if approximate:
            tags["STATISTICS_APPROXIMATE"] = "YES"
        dst.update_tags(1, **tags)


def test_the_range_read_holds_a_single_peak_pixel(tmp_path):
    # a decimated read (one pixel in 4) would miss it: the bound must hold every pixel
    z = np.full((2100, 90), 10.0, np.float32)
    z[1001, 37] = 500.0
    z[5, 5] = -3.0
    path = write_dem(tmp_path / "peak.tif", z, nodata=-9999.0, tiled=True, blockxsize=16,
                     blockysize=16)
    info = describe_dem(str(path))
    assert elevation_bounds(info) == (-3.0, 500.0)
    assert elevation_bounds(info, workers=1) == (-3.0, 500.0)
    limits = elevation_limits(info)
    assert (limits.low, limits.high, limits.from_statistics) == (-3.0, 500.0, False)


def test_all_nodata_has_no_bounds(tmp_path):
    path = write_dem(tmp_path / "empty.tif", np.full((20, 20), -9999.0, np.float32),
                     nodata=-9999.0)
    assert elevation_bounds(describe_dem(str(path))) is None
    assert elevation_limits(describe_dem(str(path))) is None


def test_exact_statistics_are_used_approximate_ones_are_not(tmp_path):
    z = fractal_terrain(64, 64, seed=3, relief=200.0).astype(np.float32)
    path = write_dem(tmp_path / "s.tif", z, nodata=-9999.0)
    info = describe_dem(str(path))
    assert statistics_bounds(info) is None
    _with_statistics(path, 1.0, 900.0)
    assert statistics_bounds(describe_dem(str(path))) == (1.0, 900.0)
    limits = elevation_limits(describe_dem(str(path)))
    assert (limits.low, limits.high, limits.from_statistics) == (1.0, 900.0, True)
    # --nodata changes which pixels count: the statistics are not the band we read
    assert statistics_bounds(describe_dem(str(path), nodata=-1.0)) is None
    _with_statistics(path, 1.0, 900.0, approximate=True)
    assert statistics_bounds(describe_dem(str(path))) is None
    assert not elevation_limits(describe_dem(str(path))).from_statistics


def test_statistics_of_a_band_whose_nodata_is_nan_are_used(tmp_path):
    z = np.arange(64, dtype=np.float32).reshape(8, 8)
    z[0, 0] = np.nan
    path = write_dem(tmp_path / "nan.tif", z, nodata=float("nan"))
    _with_statistics(path, 1.0, 63.0)
    assert statistics_bounds(describe_dem(str(path))) == (1.0, 63.0)
    assert statistics_bounds(describe_dem(str(path), nodata=-1.0)) is None


def test_statistics_give_the_shadows_of_the_range_read(tmp_path):
    z = (fractal_terrain(200, 200, seed=5, relief=300.0) + 50.0).astype(np.float32)
    plain = write_dem(tmp_path / "plain.tif", z, nodata=-9999.0)
    stated = write_dem(tmp_path / "stated.tif", z, nodata=-9999.0)
    _with_statistics(stated, float(z.min()), float(z.max()))
    options = ReliefOptions(shadows=True, lights=("315,30",))
    for path in (plain, stated):
        relief_file(str(path), str(path.with_suffix(".out.tif")), relief=options,
                    write=WriteOptions(block_size=64))
    a, _ = read(plain.with_suffix(".out.tif"))
    b, _ = read(stated.with_suffix(".out.tif"))
    assert np.array_equal(a, b)


def test_stale_statistics_fail_the_run_and_leave_no_output(tmp_path):
    z = (fractal_terrain(200, 200, seed=5, relief=300.0) + 50.0).astype(np.float32)
    path = write_dem(tmp_path / "stale.tif", z, nodata=-9999.0)
    _with_statistics(path, float(z.min()), float(z.min()) + 20.0)  # the file changed since
    out = tmp_path / "out.tif"
    with pytest.raises(ObscuranceError, match="stale"):
        relief_file(str(path), str(out), relief=ReliefOptions(shadows=True),
                    write=WriteOptions(block_size=64))
    assert not out.exists()
    # an explicit length needs no range, and no check
    relief_file(str(path), str(out), relief=ReliefOptions(shadows=True, shadow_length="50px"))
    assert out.exists()


def test_a_missing_file_is_an_input_error(tmp_path):
    z = np.zeros((8, 8), np.float32)
    path = write_dem(tmp_path / "gone.tif", z)
    info = describe_dem(str(path))
    path.unlink()
    assert statistics_bounds(info) is None
    with pytest.raises(InputError):
        elevation_bounds(info)
