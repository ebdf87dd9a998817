"""The real DEMs of ../shared/dems (skipped when the folder is absent)."""

from __future__ import annotations

import numpy as np
import pytest
import rasterio

from obscurance import MethodOptions, WriteOptions, obscurance_file

CASES = {
    "slo_ptuj_lidar1m_1000.tif": "m",
    "N44W072.hgt": "m",
    "sf_south_usgs24k_ft_converted.tif": "ft",
    "akl_tiles/DEM_BA32_4003_2013.tif": "m",
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_real_dem_runs_with_grid_and_nodata_kept(shared_dems, tmp_path, name):
    src_path = shared_dems / name
    out = tmp_path / "o.tif"
    obscurance_file(str(src_path), str(out), MethodOptions(), WriteOptions(jobs=2))
    with rasterio.open(src_path) as src, rasterio.open(out) as dst:
        assert (dst.width, dst.height, dst.crs, dst.transform) == (
            src.width, src.height, src.crs, src.transform)
        data = src.read(1, masked=True)
        result = dst.read(1)
        assert np.array_equal(result == 0, np.ma.getmaskarray(data))
        assert dst.tags()["OBSCURANCE_Z_UNIT"] == CASES[name]
        valid = result[result > 0]
        # A shading, not a constant: dark valleys and open ridges.
        assert valid.min() < 100 and valid.max() == 255 and 150 < valid.mean() < 250


def test_real_dem_block_size_and_jobs_identical(shared_dems, tmp_path):
    src = shared_dems / "sf_south_usgs24k_ft_converted.tif"
    outs = []
    for i, (block, jobs) in enumerate([(None, 1), (77, 2), (130, 1)]):
        out = tmp_path / f"o{i}.tif"
        obscurance_file(str(src), str(out), MethodOptions(piece_size="600m"),
                        WriteOptions(jobs=jobs, block_size=block, dtype="float32"))
        with rasterio.open(out) as dst:
            outs.append(dst.read(1))
    assert all(np.array_equal(outs[0], o) for o in outs[1:])


def test_srtm_geographic_pieces_square_on_ground(shared_dems, tmp_path):
    from obscurance.io.reading import describe_dem
    from obscurance.params import resolve

    res = resolve(MethodOptions(method="spline", piece_size="2km"), describe_dem(str(shared_dems / "N44W072.hgt")))
    p = res.method.params
    assert res.cell.geographic and res.cell.latitude == pytest.approx(44.5, abs=0.01)
    assert p.piece_x * res.cell.dx_m == pytest.approx(2000, rel=0.03)
    assert p.piece_y * res.cell.dy_m == pytest.approx(2000, rel=0.03)
    assert p.piece_x > p.piece_y
