"""Reading windows (halos beyond the raster, nodata variants) and atomic writing."""

from __future__ import annotations

import os

import numpy as np
import pytest
from rasterio.windows import Window

from obscurance.errors import InputError, OutputError
from obscurance.io.geotiff import AtomicGeoTIFF, OutputSpec, creation_options
from obscurance.io.reading import DemReader, describe_dem

from conftest import write_dem


def test_read_beyond_edges_is_invalid(tmp_path):
    data = np.arange(20, dtype=np.float32).reshape(4, 5)
    info = describe_dem(str(write_dem(tmp_path / "a.tif", data)))
    with DemReader(info) as reader:
        dem, valid = reader.read(Window(-2, -1, 9, 6))
        assert dem.shape == (6, 9)
        assert np.array_equal(dem[1:5, 2:7], data)
        assert valid.sum() == 20 and np.isnan(dem[0]).all()
        dem, valid = reader.read(Window(100, 100, 3, 3))
        assert not valid.any()


@pytest.mark.parametrize("dtype,nodata", [("int16", -32768), ("uint16", 0), ("float64", -9999.0),
                                          ("float32", float("nan")), ("float32", -3.4028234663852886e38)])
def test_nodata_variants(tmp_path, dtype, nodata):
    data = np.full((6, 7), 12, dtype=dtype)
    data[2, 3] = nodata
    info = describe_dem(str(write_dem(tmp_path / "a.tif", data, nodata=nodata)))
    with DemReader(info) as reader:
        dem, valid = reader.read(Window(0, 0, 7, 6))
    assert valid.sum() == 41 and not valid[2, 3]


def test_nan_without_declared_nodata_is_invalid(tmp_path):
    data = np.ones((4, 4), np.float32)
    data[1, 1] = np.nan
    info = describe_dem(str(write_dem(tmp_path / "a.tif", data)))
    assert info.nodata is None
    with DemReader(info) as reader:
        _, valid = reader.read(Window(0, 0, 4, 4))
    assert valid.sum() == 15


def test_nodata_given_adds_to_the_files(tmp_path):
    data = np.full((4, 4), 2.0, np.float32)
    data[0, 0] = 7
    data[3, 3] = 1
    info = describe_dem(str(write_dem(tmp_path / "a.tif", data, nodata=1.0)), nodata=7.0)
    with DemReader(info) as reader:
        _, valid = reader.read(Window(0, 0, 4, 4))
    assert valid.sum() == 14 and not valid[0, 0] and not valid[3, 3]


def test_describe_errors(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        describe_dem(str(tmp_path / "missing.tif"))
    junk = tmp_path / "junk.tif"
    junk.write_text("not a raster")
    with pytest.raises(InputError, match="not a raster"):
        describe_dem(str(junk))
    good = write_dem(tmp_path / "g.tif", np.zeros((3, 3), np.float32))
    with pytest.raises(InputError, match="band 2 out of range"):
        describe_dem(str(good), band=2)


def _spec(path, overwrite=False):
    return OutputSpec(str(path), "uint8", creation_options({}, "uint8"), overwrite, "obscurance", {})


def test_atomic_write_leaves_nothing_on_error(tmp_path, dem_path):
    info = describe_dem(str(dem_path))
    out = tmp_path / "out.tif"
    with pytest.raises(RuntimeError):
        with AtomicGeoTIFF(_spec(out), info) as dst:
            dst.write(Window(0, 0, 10, 10), np.ones((10, 10), np.uint8))
            raise RuntimeError("boom")
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["dem.tif"]


def test_atomic_write_keeps_existing_output_on_error(tmp_path, dem_path):
    info = describe_dem(str(dem_path))
    out = tmp_path / "out.tif"
    out.write_bytes(b"precious")
    with pytest.raises(KeyboardInterrupt):
        with AtomicGeoTIFF(_spec(out, overwrite=True), info):
            raise KeyboardInterrupt
    assert out.read_bytes() == b"precious"
    with pytest.raises(OutputError, match="exists"):
        AtomicGeoTIFF(_spec(out), info)


def test_output_that_appears_meanwhile_is_not_clobbered(tmp_path, dem_path):
    info = describe_dem(str(dem_path))
    out = tmp_path / "out.tif"
    with pytest.raises(OutputError, match="appeared"):
        with AtomicGeoTIFF(_spec(out), info):
            out.write_bytes(b"someone else's")
    assert out.read_bytes() == b"someone else's"
    assert sorted(os.listdir(tmp_path)) == ["dem.tif", "out.tif"]


def test_creation_options_user_wins():
    options = creation_options({"compress": "LZW", "BLOCKXSIZE": "256"}, "float32")
    assert options["COMPRESS"] == "LZW" and options["BLOCKXSIZE"] == "256"
    assert options["PREDICTOR"] == "3" and options["TILED"] == "YES"
    assert creation_options({}, "uint8")["PREDICTOR"] == "2"


def test_creation_options_deflate_level_and_threads():
    assert creation_options({}, "uint8")["ZLEVEL"] == "1"
    assert creation_options({"ZLEVEL": "6"}, "uint8")["ZLEVEL"] == "6"
    assert "ZLEVEL" not in creation_options({"COMPRESS": "ZSTD"}, "uint8")
    assert creation_options({}, "uint8", threads=3)["NUM_THREADS"] == "3"
    assert creation_options({}, "uint8")["NUM_THREADS"] == "ALL_CPUS"
    assert creation_options({"NUM_THREADS": "1"}, "uint8", threads=4)["NUM_THREADS"] == "1"


def test_band_scale_and_offset_are_applied(tmp_path):
    raw = np.arange(12, dtype=np.int16).reshape(3, 4)
    path = write_dem(tmp_path / "a.tif", raw, nodata=-1)
    import rasterio

    with rasterio.open(path, "r+") as dst:
        dst.scales = (0.5,)
        dst.offsets = (100.0,)
    info = describe_dem(str(path))
    with DemReader(info) as reader:
        dem, valid = reader.read(Window(0, 0, 4, 3))
        assert np.allclose(dem, raw * 0.5 + 100) and valid.all()
        dem, _ = reader.read(Window(-1, 0, 5, 3))
        assert np.allclose(dem[:, 1:], raw * 0.5 + 100)


@pytest.mark.parametrize("nodata", [-9999.0, None, float("nan")])
def test_float32_reads_mark_nodata_nan_and_infinities(tmp_path, nodata):
    raw = np.array([[1.0, -9999.0, np.nan], [np.inf, 5.0, -np.inf]], dtype=np.float32)
    path = write_dem(tmp_path / "f.tif", raw, nodata=nodata)
    with DemReader(describe_dem(str(path))) as reader:
        dem, valid = reader.read(Window(0, 0, 3, 2))
    expected = np.isfinite(raw) & (raw != -9999.0 if nodata == -9999.0 else True)
    assert np.array_equal(valid, expected)
    assert np.array_equal(np.isnan(dem), ~expected)
    assert np.array_equal(dem[expected], raw[expected])
