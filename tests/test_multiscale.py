"""The multiscale method: planes, pits and ridges, tiling, inputs, CLI, real DEMs."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from rasterio.windows import Window

from obscurance import MethodOptions, WriteOptions, obscurance_file
from obscurance.calibrate import CalibrationOptions, calibrate_dem
from obscurance.cli import main
from obscurance.methods.multiscale import (MultiscaleParams, multiscale_halo, multiscale_lattice,
                                           multiscale_obscurance)
from obscurance.tiling import crop_slices

from conftest import read, window_like_pipeline

PARAMS = MultiscaleParams(base_x=3, base_y=2, levels=3, pixel_x=10.0, pixel_y=12.0)


def test_planes_give_one():
    rows, cols = np.mgrid[0:97, 0:131].astype(np.float64)
    for plane in (np.full((97, 131), 250.0), 400.0 + 0.7 * cols - 1.3 * rows):
        w = multiscale_obscurance(plane, PARAMS, lattice_origin=(5, 11))
        assert np.allclose(w, 1.0, atol=1e-6)


def test_pit_darker_than_ridge():
    rows, cols = np.mgrid[-60:60, -60:60].astype(np.float64)
    bump = 40.0 * np.exp(-(rows ** 2 + cols ** 2) / (2 * 12.0 ** 2))
    params = MultiscaleParams(base_x=3, base_y=3, levels=3, pixel_x=1.0, pixel_y=1.0)
    pit = multiscale_obscurance(100.0 - bump, params)
    ridge = multiscale_obscurance(100.0 + bump, params)
    assert pit[60, 60] < ridge[60, 60] - 0.05
    assert ridge[60, 60] > 0.97 and np.all((pit > 0) & (pit <= 1))


def test_inputs_unmodified(terrain):
    dem = terrain.copy()
    dem[5:9, 5:9] = np.nan
    valid = np.ones(dem.shape, bool)
    valid[30:40, 50:60] = False
    before, before_valid = dem.copy(), valid.copy()
    w = multiscale_obscurance(dem, PARAMS, valid=valid)
    assert np.array_equal(dem, before, equal_nan=True) and np.array_equal(valid, before_valid)
    assert np.array_equal(np.isnan(w), np.isnan(dem) | ~valid)


@pytest.mark.parametrize("origin", [(0, 0), (7, 13)])
def test_windows_equal_whole_array(terrain, origin):
    dem = terrain.copy()
    dem[40:52, 60:90] = np.nan  # a void
    whole = multiscale_obscurance(dem, PARAMS, lattice_origin=origin)
    rows, cols = dem.shape
    halo, lattice = multiscale_halo(PARAMS), multiscale_lattice(PARAMS)
    assert lattice == (12, 8) and halo == (37, 25)
    for window in (Window(0, 0, 37, 29), Window(100, 61, 53, 71), Window(290, 180, 27, 23),
                   Window(5, 190, 300, 13)):
        sub, src, lat = window_like_pipeline(dem, window, halo, lattice, origin)
        part = multiscale_obscurance(sub, PARAMS, lattice_origin=lat,
                                     crop=crop_slices(window, src))
        expected = whole[crop_slices(window, Window(0, 0, cols, rows))]
        assert np.array_equal(part, expected, equal_nan=True)


def test_block_size_and_jobs_do_not_change_output(tmp_path, dem_path):
    method = MethodOptions(method="multiscale", piece_size="90px")

    def run(name, **write):
        out = tmp_path / name
        obscurance_file(str(dem_path), str(out), method, WriteOptions(dtype="float32", **write))
        return read(out)

    reference, profile = run("ref.tif", jobs=1)
    assert profile["tags"]["OBSCURANCE_METHOD"] == "multiscale"
    assert profile["tags"]["OBSCURANCE_PIECE_PX"] == "11x11,22x22,44x44,88x88,176x176"
    for block, jobs in [(64, 1), (37, 2), (203, 1)]:
        got, _ = run(f"b{block}j{jobs}.tif", block_size=block, jobs=jobs)
        assert np.array_equal(got, reference), (block, jobs)


def test_cli_multiscale(tmp_path, dem_path):
    out = tmp_path / "o.tif"
    result = CliRunner().invoke(main, ["run", str(dem_path), str(out), "--method", "multiscale",
                                       "--piece-size", "320m"])
    assert result.exit_code == 0, result.output
    data, profile = read(out)
    assert profile["tags"]["OBSCURANCE_METHOD"] == "multiscale"
    assert data[data > 0].min() < data[data > 0].max() == 255
    bad = CliRunner().invoke(main, ["run", str(dem_path), str(tmp_path / "p.tif"),
                                    "--method", "multiscale", "--offset", "1m"])
    assert bad.exit_code != 0 and "--offset" in bad.output


def test_real_dem_correlation(shared_dems):
    """Defaults against the horizon defaults on a real DEM: r 0.952 measured (4 x 384² px)."""
    result = calibrate_dem(str(shared_dems / "sf_south_usgs24k_ft_converted.tif"),
                           CalibrationOptions(samples=2, window=256))
    assert result.methods["multiscale"]["pearson_r"] > 0.9
    assert result.methods["multiscale"]["pearson_r"] > result.methods["spline"]["pearson_r"]
