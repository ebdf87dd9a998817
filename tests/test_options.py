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


# ------------------------------------------------------- 6. only our line on stderr
def test_a_picture_is_not_georeferenced_without_rasterios_warning(tmp_path):
    import rasterio

    png = tmp_path / "x.png"
    with rasterio.open(png, "w", driver="PNG", width=40, height=30, count=1,
                       dtype="uint8") as dst:
        dst.write(np.zeros((1, 30, 40), np.uint8))
    proc = obscurance("run", png, tmp_path / "o.tif")
    assert_one_line_error(proc, 1, "not georeferenced")
    assert proc.stderr.count("\n") == 1, proc.stderr


@pytest.mark.parametrize("size", [200, 400, 3000])
@pytest.mark.parametrize("header_first", [True, False])
def test_a_truncated_header_is_said_to_be_truncated(tmp_path, small_dem, size, header_first):
    dem = small_dem
    if header_first:  # the directory first, as GDAL writes a file at once
        dem = write_dem(tmp_path / "plain.tif", fractal_terrain(90, 120, seed=3))
    truncated = tmp_path / "cut.tif"
    truncated.write_bytes(dem.read_bytes()[:size])
    proc = obscurance("run", truncated, tmp_path / "o.tif")
    assert_one_line_error(proc, 1, "truncated")
    assert "CRS" not in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr


def test_gdals_lines_are_folded_into_our_error():
    from obscurance.cli.stderrfold import fold_into

    held = "_tiffWriteProc: No space left on device.\n" * 6 + "_tiffSeekProc: x.\n"
    folded = fold_into("o.tif: cannot write (disk full)", held)
    assert folded == ("o.tif: cannot write (disk full) (GDAL: _tiffWriteProc: No space left "
                      "on device; _tiffSeekProc: x)")
    assert fold_into("no space left on device", "No space left on device.\n") == \
        "no space left on device"


def test_c_level_messages_on_stderr_are_held_back_and_folded(tmp_path, small_dem):
    """A C library writing on descriptor 2 while the command fails (as libtiff does for each
    failed write of a full disk): one line on stderr, with the library's message in it."""
    import sys

    script = (
        "import ctypes, os, sys\n"
        "import obscurance.api as api\n"
        "real = api.run_planned\n"
        "def failing(*a, **k):\n"
        "    libc = ctypes.CDLL(None)\n"
        "    for _ in range(6):\n"
        "        os.write(2, b'_tiffWriteProc: No space left on device.\\n')\n"
        "    from obscurance.errors import OutputError\n"
        "    raise OutputError('o.tif: cannot write (disk full)')\n"
        "import obscurance.cli.run as cli_run\n"
        "cli_run.run_planned = failing\n"
        "from obscurance.cli import main\n"
        "sys.argv = ['obscurance', 'run', sys.argv[1], sys.argv[2]]\n"
        "main()\n")
    import subprocess

    proc = subprocess.run([sys.executable, "-c", script, str(small_dem), str(tmp_path / "o.tif")],
                          capture_output=True, text=True, timeout=120)
    assert_one_line_error(proc, 1, "disk full", "GDAL: _tiffWriteProc: No space left on device")
    assert proc.stderr.count("_tiffWriteProc") == 1, proc.stderr


# ------------------------------------------------------------ 7. --crs for a CRS-less DEM
def test_crs_given_for_a_crs_less_dem_gives_the_georeferenced_output(tmp_path, small_dem):
    import rasterio

    with rasterio.open(small_dem) as src:
        profile, data = src.profile, src.read(1)
    profile.pop("crs")
    bare = tmp_path / "bare.tif"
    with rasterio.open(bare, "w", **profile) as dst:
        dst.write(data, 1)
    before = bare.read_bytes()
    refused = obscurance("run", bare, tmp_path / "r.tif")
    assert_one_line_error(refused, 1, "has no CRS", "--crs")
    given = obscurance("run", bare, tmp_path / "given.tif", "--crs", "EPSG:32633")
    reference = obscurance("run", small_dem, tmp_path / "ref.tif")
    assert given.returncode == 0 and reference.returncode == 0, given.stderr
    assert bare.read_bytes() == before
    with rasterio.open(tmp_path / "given.tif") as a, rasterio.open(tmp_path / "ref.tif") as b:
        assert a.crs == b.crs and a.transform == b.transform
        assert np.array_equal(a.read(1), b.read(1))
    assert_one_line_error(obscurance("run", bare, tmp_path / "x.tif", "--crs", "EPSG:0"), 2,
                          "--crs")


# ------------------------------------------------------------------- 8. rio obscurance -h
def test_rio_obscurance_h_is_help():
    import shutil
    import subprocess
    import sys

    rio = shutil.which("rio") or str(Path(sys.executable).with_name("rio"))
    if not Path(rio).exists():
        pytest.skip("rio is not installed")
    proc = subprocess.run([rio, "obscurance", "-h"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "Usage: rio obscurance" in proc.stdout and "--piece-size" in proc.stdout


# --------------------------------------------- 9. batch recognises our own outputs
def test_batch_skips_our_outputs_whatever_their_name(tmp_path):
    tiles = tmp_path / "tiles"
    tiles.mkdir()
    write_dem(tiles / "a.tif", fractal_terrain(60, 70, seed=31), nodata=-9999.0, units="m")
    first = obscurance("batch", tiles, "--out-dir", tiles, "--suffix", "_shade")
    assert first.returncode == 0, first.stderr
    (tiles / "a_shade.tif").rename(tiles / "renamed.tif")
    again = obscurance("batch", tiles, "--out-dir", tmp_path / "relief", "--product", "relief")
    assert again.returncode == 0, again.stderr
    assert sorted(p.name for p in (tmp_path / "relief").iterdir()) == ["a_relief.tif"]
    assert "skipped 1 obscurance output" in again.stderr and "renamed.tif" in again.stderr


def test_batch_with_an_empty_suffix_runs_again_over_its_folder(tmp_path):
    tiles = tmp_path / "tiles"
    tiles.mkdir()
    write_dem(tiles / "b.asc", fractal_terrain(40, 50, seed=32),
              driver="AAIGrid", nodata=-9999.0)
    for _ in range(2):
        proc = obscurance("batch", tiles, "--out-dir", tiles, "--suffix", "")
        assert proc.returncode == 0, proc.stderr
    assert "skipped 1 obscurance output" in proc.stderr and "1 skipped" in proc.stderr


# ------------------------------------------------------------------ 10. all nodata
@pytest.mark.parametrize("quiet", [[], ["-q"]])
def test_all_nodata_input_warns_on_stderr(tmp_path, quiet):
    dem = write_dem(tmp_path / "void.tif", np.full((40, 50), -9999.0, np.float32),
                    nodata=-9999.0)
    proc = obscurance("run", dem, tmp_path / "o.tif", *quiet)
    assert proc.returncode == 0, proc.stderr
    assert "Warning" in proc.stderr and "every pixel is nodata" in proc.stderr
    tiles = tmp_path / "tiles"
    tiles.mkdir()
    write_dem(tiles / "t.tif", np.full((40, 50), 7.0, np.float32), nodata=-9999.0)
    batch = obscurance("batch", tiles, "--out-dir", tmp_path / "out", "--nodata", "7", *quiet)
    assert batch.returncode == 0, batch.stderr
    assert "every pixel is nodata" in batch.stderr


# -------------------------------------------------------- 4. weights that saturate
@pytest.mark.parametrize("quiet", [[], ["-q"]])
def test_relief_weights_that_saturate_warn_with_the_clipped_share(tmp_path, small_dem, quiet):
    proc = obscurance("relief", small_dem, tmp_path / "o.tif", "--ambient", "2", "--diffuse",
                      "2", *quiet)
    assert proc.returncode == 0, proc.stderr
    warning = [line for line in proc.stderr.splitlines() if line.startswith("Warning")]
    assert len(warning) == 1 and "clipped to white" in warning[0], proc.stderr
    share = float(warning[0].split("Warning: ")[1].split(" %")[0])
    assert share == pytest.approx(100 * (read_band(tmp_path / "o.tif") == 255).mean(), abs=0.1)
    plain = obscurance("relief", small_dem, tmp_path / "p.tif", "-q")
    assert plain.returncode == 0 and "Warning" not in plain.stderr, plain.stderr


def test_relief_weights_both_zero_are_refused(tmp_path, small_dem):
    assert_one_line_error(obscurance("relief", small_dem, tmp_path / "o.tif", "--ambient", "0",
                                     "--diffuse", "0"), 2, "--ambient 0 --diffuse 0")


# ------------------------------------------- 12. projections whose scale is not 1
def ground_pixel(proc) -> tuple[float, float]:
    line = report_line(proc, "ground pixel:")
    dx, dy = line.split("ground pixel: ")[1].split(" m")[0], line.split(" x ")[1].split(" m")[0]
    return float(dx), float(dy)


def test_web_mercator_pixels_are_their_ground_size(tmp_path):
    """The same heights on a 10 m UTM grid and on Web Mercator pixels of 10 m of ground at
    46.2 N (nominal 10 m x sec 46.2 = 14.45 m): the same shading."""
    import math

    z = fractal_terrain(90, 110, seed=41, relief=150.0)
    # the origin a whole number of pixels away from the UTM grid's in the global lattice
    # (pieces of 32 and 64 px): pieces fall on the same pixels
    col0, row0 = 50000 + 64 * 422, 520000 - 64 * 1859
    nominal = 10.0 / math.cos(math.radians(46.2))
    for _ in range(8):  # pixels of 10 m of ground at the raster's centre
        centre_y = (row0 - 45) * nominal
        latitude = math.degrees(2 * math.atan(math.exp(centre_y / 6378137.0)) - math.pi / 2)
        nominal = 10.0 / math.cos(math.radians(latitude))
    merc = write_dem(tmp_path / "merc.tif", z, crs="EPSG:3857", units="m",
                     transform=from_origin(col0 * nominal, row0 * nominal, nominal, nominal))
    utm = write_dem(tmp_path / "utm.tif", z, crs="EPSG:32633", units="m")
    shaded = obscurance("run", merc, tmp_path / "merc_o.tif", "--dtype", "float32")
    reference = obscurance("run", utm, tmp_path / "utm_o.tif", "--dtype", "float32")
    assert shaded.returncode == 0 and reference.returncode == 0, shaded.stderr
    dx, dy = ground_pixel(shaded)
    assert dx == pytest.approx(10.0, rel=2e-3) and dy == pytest.approx(10.0, rel=2e-3)
    assert f"projection scale {nominal / 10.0:.4g} (east-west)" in shaded.stderr
    a, b = read_band(tmp_path / "merc_o.tif"), read_band(tmp_path / "utm_o.tif")
    assert np.abs(a - b).max() < 0.01, np.abs(a - b).max()


def test_equirectangular_east_west_scale(tmp_path):
    """World Equidistant Cylindrical (EPSG:4087) at 60 N: pixels are half as wide on the
    ground as on the map, and as tall."""
    z = fractal_terrain(60, 80, seed=42, relief=300.0)
    y60 = 6378137.0 * math.radians(60.0) if (math := __import__("math")) else 0.0
    dem = write_dem(tmp_path / "eqc.tif", z, crs="EPSG:4087", units="m",
                    transform=from_origin(0.0, y60 + 30 * 100.0, 100.0, 100.0))
    proc = obscurance("run", dem, tmp_path / "o.tif")
    assert proc.returncode == 0, proc.stderr
    dx, dy = ground_pixel(proc)
    assert dx == pytest.approx(50.0, rel=5e-3) and dy == pytest.approx(100.0, rel=5e-3)


def test_utm_near_its_central_meridian_is_unchanged(tmp_path, small_dem):
    proc = obscurance("run", small_dem, tmp_path / "o.tif")
    assert proc.returncode == 0, proc.stderr
    assert ground_pixel(proc) == (10.0, 10.0) and "projection scale" not in proc.stderr


# -------------------------------------------- 5. the halo reported, the first run's memory
def test_the_reported_halo_is_never_larger_than_the_raster(tmp_path, small_dem):
    proc = obscurance("run", small_dem, tmp_path / "o.tif", "--method", "horizon", "--radius",
                      "1e9")
    assert proc.returncode == 0, proc.stderr
    halo = report_line(proc, "halo ").split("halo ")[1].split(" px")[0]
    hx, hy = (int(v) for v in halo.split(" x "))
    assert (hx, hy) == (120, 90)  # the raster: no window reads beyond it
    shadows = obscurance("relief", small_dem, tmp_path / "r.tif", "--shadows",
                         "--shadow-length", "100km")
    halo = report_line(shadows, "cast shadows").split("halo ")[1].split(" px")[0]
    assert all(int(v) <= 120 for v in halo.split(" x ")), shadows.stderr


PEAK_RSS = ("import resource, subprocess, sys; "
            "done = subprocess.run(sys.argv[1:], capture_output=True); "
            "print(done.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")


def peak_rss_mb(*args, env) -> float:
    """Exit status and peak resident memory (MB) of the largest process of a command."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", PEAK_RSS, sys.executable, "-m", "obscurance",
                           *map(str, args)], capture_output=True, text=True, env=env,
                          timeout=900)
    status, kilobytes = done.stdout.split()
    assert status == "0", done
    return int(kilobytes) / 1024.0


def test_the_compiling_first_run_stays_within_the_memory_limit(tmp_path):
    """numba compiles the kernels at a first run: its peak memory stays within a warm tiny
    run's plus --memory-limit plus 20 MB (the compilation happens in processes whose memory
    is given back before the run's windows take theirs).

    The cache is a copy of this session's compiled kernels without the largest,
    ``horizon_rows`` (whose compilation sets the first run's peak: docs/performance.md), and
    without the marks of runs whose kernels are all cached: as a chain stopped part-way
    leaves it, or another method's runs. The first run compiles that one in the chain, not
    beside its windows (with an empty session cache: all of them)."""
    import os
    import shutil

    from obscurance import kernel_cache

    cache = tmp_path / "kernel-cache"
    warm = kernel_cache.cache_location().folder
    if warm is not None and warm.is_dir():
        shutil.copytree(warm, cache / "numba" / warm.name,
                        ignore=shutil.ignore_patterns("_horizon_kernels.horizon_rows-*",
                                                       "ready"))
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache"),
           "OBSCURANCE_CACHE_DIR": str(cache)}
    env.pop("OBSCURANCE_NO_PRECOMPILE", None)
    big = write_dem(tmp_path / "big.tif", fractal_terrain(2401, 1201, seed=51, relief=900.0),
                    units="m")
    tiny = write_dem(tmp_path / "tiny.tif", fractal_terrain(40, 40, seed=52), units="m")
    # a radius whose windows fit the limit (the far field of a radius as long as the raster's
    # diagonal needs about 112 B a pixel of the whole raster: a clear error at 137MB)
    args = ["--method", "horizon", "--radius", "400px", "--memory-limit", "137MB", "-q",
            "--overwrite"]
    first = peak_rss_mb("run", big, tmp_path / "big_o.tif", *args, env=env)
    peak_rss_mb("run", tiny, tmp_path / "tiny_o.tif", *args, env=env)
    fixed = peak_rss_mb("run", tiny, tmp_path / "tiny_o.tif", *args, env=env)
    assert first <= fixed + 137 + 20, (first, fixed)


def test_the_docs_table_of_method_options_is_the_codes():
    from obscurance.optiontable import markdown_table

    page = (Path(__file__).resolve().parents[1] / "docs" / "options.md").read_text()
    generated = page.split("<!-- generated: python -m obscurance.optiontable -->\n")[1]
    assert generated.split("<!-- end generated -->")[0] == markdown_table()
