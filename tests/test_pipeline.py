"""File to file: equivalence with the array method, block sizes, jobs, units, georeferencing."""

from __future__ import annotations

import numpy as np
import pytest
import rasterio
from rasterio.transform import from_origin

from obscurance import MethodOptions, WriteOptions, obscurance_file
from obscurance.engine.tiling import global_origin

from conftest import encode, read, write_dem

METHOD = MethodOptions(method="spline", piece_size="9px", offset="-0.5m", decay="0.2/m")


def run_to(tmp_path, src, name, method=METHOD, **write):
    out = tmp_path / name
    obscurance_file(str(src), str(out), method, WriteOptions(**write))
    return out


@pytest.mark.parametrize("dtype", ["byte", "float32"])
def test_block_size_and_jobs_do_not_change_output(tmp_path, dem_path, dtype):
    reference, _ = read(run_to(tmp_path, dem_path, "ref.tif", dtype=dtype, jobs=1))
    for block, jobs in [(64, 1), (100, 2), (37, 3), (203, 1), (1000, 2), (100, 3)]:
        got, _ = read(run_to(tmp_path, dem_path, f"b{block}j{jobs}.tif", dtype=dtype,
                             block_size=block, jobs=jobs))
        assert np.array_equal(got, reference), (block, jobs)


def test_georeferencing_and_metadata_kept(tmp_path, dem_path):
    out = run_to(tmp_path, dem_path, "o.tif", jobs=1)
    with rasterio.open(dem_path) as src, rasterio.open(out) as dst:
        assert (dst.width, dst.height) == (src.width, src.height)
        assert dst.crs == src.crs and dst.transform == src.transform
        assert dst.tags()["AREA_OR_POINT"] == src.tags()["AREA_OR_POINT"]
        assert dst.nodata == 0 and dst.dtypes[0] == "uint8"
        assert dst.descriptions[0] == "obscurance"
        tags = dst.tags()
        assert tags["OBSCURANCE_METHOD"] == "spline" and "OBSCURANCE_VERSION" in tags
        assert tags["OBSCURANCE_PIECE_PX"] == "9x9"
        stats = dst.tags(1)
        data = dst.read(1)
        assert float(stats["STATISTICS_MINIMUM"]) == data[data > 0].min()
        assert float(stats["STATISTICS_MEAN"]) == pytest.approx(data[data > 0].mean())
        assert dst.profile["tiled"] and dst.profile["blockxsize"] == 512
        assert dst.compression.name == "deflate"


def test_nodata_exactly_where_input_nodata(tmp_path, dem_path):
    src, _ = read(dem_path)
    out, _ = read(run_to(tmp_path, dem_path, "o.tif", jobs=1))
    assert np.array_equal(out == 0, src == -9999)
    assert out[src != -9999].min() >= 1


def test_relief_byte_encoding_like_gdaldem():
    w = np.array([0.0, 1.0, 0.5, np.nan], np.float32)
    assert encode(w, "uint8", "relief").tolist() == [1, 255, 128, 0]
    assert encode(w, "float32").tolist() == [0.0, 1.0, 0.5, -9999.0]


def test_feet_and_metres_give_the_same_output(tmp_path, terrain):
    metres = write_dem(tmp_path / "m.tif", terrain, units="m")
    feet = write_dem(tmp_path / "ft.tif", (terrain / 0.3048).astype(np.float32), units="ft")
    for method in (METHOD, MethodOptions(piece_size="90m"), MethodOptions()):
        a, _ = read(run_to(tmp_path, metres, "a.tif", method, dtype="float32", jobs=1, overwrite=True))
        b, _ = read(run_to(tmp_path, feet, "b.tif", method, dtype="float32", jobs=1, overwrite=True))
        np.testing.assert_allclose(a, b, atol=2e-4)


def test_z_unit_override(tmp_path, terrain):
    feet_unlabelled = write_dem(tmp_path / "ft.tif", (terrain / 0.3048).astype(np.float32))
    metres = write_dem(tmp_path / "m.tif", terrain, units="m")
    a, _ = read(run_to(tmp_path, metres, "a.tif", MethodOptions(), dtype="float32", jobs=1))
    b, _ = read(run_to(tmp_path, feet_unlabelled, "b.tif", MethodOptions(z_unit="ft"),
                       dtype="float32", jobs=1))
    np.testing.assert_allclose(a, b, atol=2e-4)


def test_geographic_equals_projected_with_same_ground_pixels(tmp_path, terrain):
    step = 1 / 1200
    geo_t = from_origin(-72.0 + 0.25 * step, 45.0 - 0.25 * step, step, step)
    geo = write_dem(tmp_path / "geo.tif", terrain, crs="EPSG:4326", transform=geo_t)
    from obscurance.io.reading import describe_dem
    from obscurance.params import resolve
    res = resolve(MethodOptions(method="spline", piece_size="32px"), describe_dem(str(geo)))
    dx, dy = res.cell.dx_m, res.cell.dy_m
    row0, col0 = global_origin(geo_t)
    proj_t = from_origin((col0 + 0.25) * dx, -(row0 + 0.25) * dy, dx, dy)
    # a Transverse Mercator whose central meridian runs through the raster (scale 1 there:
    # the map pixel is the ground pixel), with the geographic raster's lattice origin
    tmerc = (f"+proj=tmerc +lat_0=45 +lon_0=-72 +k=1 +x_0={(col0 + 0.25) * dx!r} "
             f"+y_0={-(row0 + 0.25) * dy!r} +ellps=WGS84 +units=m +no_defs")
    proj = write_dem(tmp_path / "proj.tif", terrain, crs=tmerc, transform=proj_t)
    assert global_origin(proj_t) == (row0, col0)
    for method in (MethodOptions(method="spline", piece_size="1000m", decay="0.05/m"), MethodOptions()):
        a, _ = read(run_to(tmp_path, geo, "a.tif", method, dtype="float32", jobs=1, overwrite=True))
        b, _ = read(run_to(tmp_path, proj, "b.tif", method, dtype="float32", jobs=1, overwrite=True))
        np.testing.assert_allclose(a, b, atol=1e-6)


def test_geographic_piece_is_square_on_the_ground(tmp_path, terrain):
    step = 1 / 1200
    geo = write_dem(tmp_path / "geo.tif", terrain, crs="EPSG:4326",
                    transform=from_origin(10.0, 60.5, step, step))
    from obscurance.io.reading import describe_dem
    from obscurance.params import resolve
    params = resolve(MethodOptions(method="spline", piece_size="1000m"), describe_dem(str(geo))).method.params
    # At 60.4 N a 3" pixel is ~46 m wide and ~93 m tall.
    assert params.piece_x == round(1000 / 46.0) or abs(params.piece_x - 1000 / 46.0) < 1
    assert params.piece_y == 11


@pytest.mark.parametrize("dtype,nodata", [("int16", -32768), ("uint16", None), ("float64", None),
                                          ("float32", float("nan")), ("float32", -3.4e38)])
def test_input_dtypes_and_nodata(tmp_path, terrain, dtype, nodata):
    data = terrain.astype(dtype)
    if nodata is not None:
        data[10:20, 10:20] = nodata
    src = write_dem(tmp_path / "in.tif", data, nodata=nodata)
    out, profile = read(run_to(tmp_path, src, "o.tif", jobs=1))
    if nodata is not None:
        assert (out[10:20, 10:20] == 0).all()
        assert (out != 0).sum() == out.size - 100
    else:
        assert (out != 0).all()


def test_all_nodata_input(tmp_path):
    src = write_dem(tmp_path / "in.tif", np.full((40, 50), -9999, np.float32), nodata=-9999)
    out, profile = read(run_to(tmp_path, src, "o.tif", jobs=1))
    assert (out == 0).all()
    assert "STATISTICS_MEAN" not in profile["band_tags"]


@pytest.mark.parametrize("shape", [(1, 40), (40, 1), (3, 3), (2, 5)])
@pytest.mark.parametrize("method, expected", [
    (MethodOptions(method="spline", piece_size="2px", offset="-0.5m", decay="0.2/m"),
     float(np.exp(-0.1))),
    (MethodOptions(method="spline", offset="-0.5m", decay="0.2/m"), float(np.exp(-0.1))),
    (MethodOptions(method="horizon", radius="50m", decay="0.05/m", directions=8), 1.0)])
def test_tiny_rasters_on_a_plane(tmp_path, shape, method, expected):
    """A tilted plane: the spline gives L = 0, so W = exp(k C) (with the explicit and the
    default piece size, which is clamped to the raster); no terrain rises above a plane, so
    true obscurance (horizon) is 1. Catches: pieces or halos not clamped to a tiny raster
    (the horizon's radius exceeds it), nodata invented at its edges, C or k in the wrong
    unit, the pixel size lost for a one-row raster."""
    rows, cols = shape
    plane = (0.3 * np.arange(cols)[None, :] - 0.2 * np.arange(rows)[:, None] + 50.0)
    src = write_dem(tmp_path / "in.tif", plane.astype(np.float32), units="m")
    out, _ = read(run_to(tmp_path, src, "o.tif", method, dtype="float32", jobs=1))
    assert out.shape == shape
    np.testing.assert_allclose(out, expected, rtol=2e-6)


@pytest.mark.parametrize("driver,ext", [("AAIGrid", "asc"), ("ENVI", "bil")])
def test_other_gdal_formats(tmp_path, terrain, driver, ext):
    src = write_dem(tmp_path / f"in.{ext}", terrain, driver=driver)
    tif = write_dem(tmp_path / "in.tif", terrain)
    a, _ = read(run_to(tmp_path, src, "a.tif", jobs=1))
    b, _ = read(run_to(tmp_path, tif, "b.tif", jobs=1))
    assert np.array_equal(a, b)


def test_creation_options_pass_through(tmp_path, dem_path):
    out = run_to(tmp_path, dem_path, "o.tif", jobs=1,
                 creation_options={"COMPRESS": "LZW", "BLOCKXSIZE": "256", "BLOCKYSIZE": "256"})
    with rasterio.open(out) as dst:
        assert dst.compression.name == "lzw" and dst.block_shapes[0] == (256, 256)


@pytest.mark.parametrize("layout", [dict(tiled=True, blockxsize=32, blockysize=48),
                                    dict(tiled=False, blockysize=3)])
def test_input_block_layout_does_not_change_output(tmp_path, dem_path, layout):
    """Tiled or stripped input, decoded through the shared block cache: the same output."""
    data, profile = read(dem_path)
    other = tmp_path / "layout.tif"
    write_dem(other, data, transform=profile["transform"], nodata=profile["nodata"],
              compress="deflate", **layout)
    reference, _ = read(run_to(tmp_path, dem_path, "ref.tif", jobs=1))
    for jobs, block in [(1, 37), (2, 64), (3, 100)]:
        got, _ = read(run_to(tmp_path, other, f"o{jobs}.tif", jobs=jobs, block_size=block))
        assert np.array_equal(got, reference), (layout, jobs, block)


def test_out_of_memory_in_a_window_is_a_clean_error(tmp_path, dem_path, monkeypatch):
    from obscurance.errors import ObscuranceError
    from obscurance.methods import SplineMethod

    def exhausted(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(SplineMethod, "compute", exhausted)
    for jobs in (1, 2):
        with pytest.raises(ObscuranceError, match="out of memory"):
            run_to(tmp_path, dem_path, f"o{jobs}.tif", jobs=jobs, block_size=64)
        assert not [p for p in tmp_path.iterdir() if p.name.endswith(".partial")]
        assert not (tmp_path / f"o{jobs}.tif").exists()
