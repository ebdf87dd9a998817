"""Options that mean one thing everywhere (issue 26), run as a user runs the command line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rasterio.transform import from_origin

from conftest import (assert_one_line_error, fractal_terrain, obscurance, read_band,
                      write_dem)


def collar_and_sea_dem(path: Path) -> tuple[Path, np.ndarray, np.ndarray]:
    """Terrain with a -32767 collar (the file's nodata) and a bay at 0: the DEM, where the
    collar is and where the bay is."""
    z = fractal_terrain(96, 130, seed=5, relief=200.0)
    collar = np.zeros(z.shape, bool)
    collar[:, :9] = True
    collar[:7, :] = True
    bay = np.zeros(z.shape, bool)
    bay[60:, 80:] = True
    z[bay] = 0.0
    z[collar] = -32767.0
    return write_dem(path, z.astype(np.int16), nodata=-32767, units="m"), collar, bay


# ------------------------------------------------------------------ 1. --nodata adds
@pytest.mark.parametrize("given", [["--nodata", "0"], ["--nodata", "0,-32767"],
                                   ["--nodata", "0", "--nodata", "-32767"]])
def test_nodata_adds_to_the_files_own(tmp_path, given):
    dem, collar, bay = collar_and_sea_dem(tmp_path / "dem.tif")
    out = tmp_path / "out.tif"
    proc = obscurance("run", dem, out, *given)
    assert proc.returncode == 0, proc.stderr
    values = read_band(out)
    assert (values[collar] == 0).all(), "the file's own nodata became terrain"
    assert (values[bay] == 0).all(), "--nodata 0 did not mask the bay"
    assert (values[~collar & ~bay] > 0).all()
    assert "nodata -32767, 0" in proc.stderr


def test_nodata_adds_in_batch(tmp_path):
    dem, collar, bay = collar_and_sea_dem(tmp_path / "dem.tif")
    proc = obscurance("batch", dem, "--out-dir", tmp_path / "out", "--nodata", "0")
    assert proc.returncode == 0, proc.stderr
    values = read_band(tmp_path / "out" / "dem_obscurance.tif")
    assert (values[collar] == 0).all() and (values[bay] == 0).all()
    assert (values[~collar & ~bay] > 0).all()


def test_nodata_not_a_number(tmp_path):
    dem, _, _ = collar_and_sea_dem(tmp_path / "dem.tif")
    assert_one_line_error(obscurance("run", dem, tmp_path / "o.tif", "--nodata", "0,sea"), 2,
                          "--nodata")


# ------------------------------------------------------- 2. one rule for bare numbers
def geographic_dem(path: Path) -> Path:
    """A 3-arc-second DEM at 45 N (EPSG:4326)."""
    z = fractal_terrain(120, 150, seed=7, relief=400.0)
    return write_dem(path, z, crs="EPSG:4326", nodata=-9999.0,
                     transform=from_origin(10.0, 45.1, 1 / 1200, 1 / 1200))


def report_line(proc, start: str) -> str:
    lines = [line.strip() for line in proc.stderr.splitlines() if start in line]
    assert lines, proc.stderr
    return lines[0]


def test_bare_shadow_length_is_pixels_like_every_length(tmp_path):
    dem = geographic_dem(tmp_path / "geo.tif")
    bare, px = (obscurance("relief", dem, tmp_path / f"{name}.tif", "--shadows",
                           "--shadow-length", value)
                for name, value in (("bare", "50"), ("px", "50px")))
    assert bare.returncode == 0 and px.returncode == 0, bare.stderr + px.stderr
    assert "clamped" not in report_line(bare, "cast shadows")
    assert np.array_equal(read_band(tmp_path / "bare.tif"), read_band(tmp_path / "px.tif"))


@pytest.mark.parametrize("option, method", [("--radius", "horizon"),
                                            ("--piece-size", "multiscale")])
def test_degrees_and_every_unit_for_every_length(tmp_path, option, method):
    dem = geographic_dem(tmp_path / "geo.tif")
    for value in ("0.01deg", "2953us-ft", "90000cm", "10"):
        proc = obscurance("run", dem, tmp_path / "o.tif", "--method", method, option, value,
                          "--overwrite", "-q")
        assert proc.returncode == 0, (value, proc.stderr)


def test_degrees_on_a_projected_crs_refused(tmp_path, small_dem):
    assert_one_line_error(obscurance("run", small_dem, tmp_path / "o.tif", "--method",
                                     "horizon", "--radius", "0.01deg"),
                          2, "--radius", "geographic")


# ------------------------------------------------ 3. options the method does not take
@pytest.mark.parametrize("method, args, users", [
    ("multiscale", ["--radius", "20px"], "--method horizon only"),
    ("multiscale", ["--directions", "8"], "--method horizon only"),
    ("spline", ["--radius", "20px"], "--method horizon only"),
    ("spline", ["--directions", "8"], "--method horizon only"),
    ("multiscale", ["--decay", "0.1/m"], "--method spline or horizon only"),
    ("multiscale", ["--offset", "-1m"], "--method spline only"),
    ("horizon", ["--offset", "-1m"], "--method spline only"),
    ("spline", ["--horizon-algorithm", "exact"], "--method horizon only"),
])
def test_an_option_the_method_ignores_is_refused(tmp_path, small_dem, method, args, users):
    out = tmp_path / "o.tif"
    proc = obscurance("run", small_dem, out, "--method", method, *args)
    assert_one_line_error(proc, 2, args[0], users, f"not by --method {method}")
    assert not out.exists()


# ------------------------------------------------------------- 13. vertical exaggeration
@pytest.mark.parametrize("command", [["run"], ["relief", "--shadows"],
                                     ["run", "--method", "horizon", "--radius", "30px"]])
def test_z_factor_two_is_the_dem_with_doubled_heights(tmp_path, command):
    z = fractal_terrain(70, 90, seed=11, relief=40.0)
    z[5:9, 10:20] = -9999.0
    plain = write_dem(tmp_path / "plain.tif", z, nodata=-9999.0, units="m")
    doubled = write_dem(tmp_path / "doubled.tif", np.where(z == -9999.0, z, 2 * z),
                        nodata=-9999.0, units="m")
    exaggerated = obscurance(command[0], plain, tmp_path / "z2.tif", *command[1:], "-z", "2")
    reference = obscurance(command[0], doubled, tmp_path / "ref.tif", *command[1:])
    assert exaggerated.returncode == 0 and reference.returncode == 0, exaggerated.stderr
    assert "heights x 2" in exaggerated.stderr
    assert np.array_equal(read_band(tmp_path / "z2.tif"), read_band(tmp_path / "ref.tif"))
    assert not np.array_equal(read_band(tmp_path / "z2.tif"),
                              read_band(obscurance(command[0], plain, tmp_path / "z1.tif",
                                                   *command[1:]) and tmp_path / "z1.tif"))


def test_z_factor_in_batch(tmp_path):
    z = fractal_terrain(70, 90, seed=12, relief=40.0)
    write_dem(tmp_path / "a" / "t.tif" if (tmp_path / "a").mkdir() is None else None, z,
              nodata=-9999.0, units="m")
    write_dem(tmp_path / "b" / "t.tif" if (tmp_path / "b").mkdir() is None else None, 2 * z,
              nodata=-9999.0, units="m")
    for folder, extra in (("a", ["--z-factor", "2"]), ("b", [])):
        proc = obscurance("batch", tmp_path / folder, "--out-dir", tmp_path / f"out_{folder}",
                          "--product", "relief", *extra)
        assert proc.returncode == 0, proc.stderr
    assert np.array_equal(read_band(tmp_path / "out_a" / "t_relief.tif"),
                          read_band(tmp_path / "out_b" / "t_relief.tif"))


@pytest.mark.parametrize("value", ["0", "-1", "nan", "two"])
def test_z_factor_must_be_positive(tmp_path, small_dem, value):
    assert_one_line_error(obscurance("run", small_dem, tmp_path / "o.tif", "--z-factor", value),
                          2, "--z-factor")
