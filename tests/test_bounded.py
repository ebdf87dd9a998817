"""Bounded by the raster, not by the option (issues 10 and 11): a radius or a shadow length
past the raster's diagonal gives the diagonal's output, halos never read past the raster, and
windows fit the memory limit. Checks of what a command computes run in this process (click's
runner); error exits run as a subprocess.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from conftest import (assert_one_line_error, fractal_terrain, invoke_all, obscurance_all,
                      read_band, write_dem)


# ---------------------------------------------------------------- bounded by the raster
@pytest.mark.parametrize("command,option,lengths", [
    (["run", "--method", "horizon", "--directions", "8"], "--radius", ("152", "15000", "1e12m")),
    (["relief", "--shadows", "--light", "300,10"], "--shadow-length",
     ("152px", "100km", "1e15m")),
])
def test_a_length_past_the_diagonal_gives_the_diagonal(tmp_path, small_dem, command, option,
                                                       lengths):
    """A radius or a shadow length past the raster's diagonal (hypot(90, 120) = 150 px): the
    output of one just past it, and the report says it was clamped."""
    procs = obscurance_all(*([command[0], small_dem, tmp_path / f"out{i}.tif", *command[1:],
                              option, length, "--dtype", "float32"]
                             for i, length in enumerate(lengths)))
    outs = []
    for i, proc in enumerate(procs):
        assert proc.returncode == 0, proc.stderr
        outs.append(read_band(tmp_path / f"out{i}.tif"))
    assert np.array_equal(outs[0], outs[1]) and np.array_equal(outs[0], outs[2])
    assert all("clamped" in proc.stderr for proc in procs[1:])


@pytest.mark.parametrize("command,option,lengths", [
    (["relief", "--shadows", "--light", "300,15"], "--shadow-length",
     ("480px", "850px", "1000000px")),
    (["run", "--method", "horizon", "--directions", "8"], "--radius", ("480", "850", "1000000")),
], ids=["shadow-length", "radius"])
def test_long_halos_on_a_small_raster_read_it_once_within_the_default_limit(
        tmp_path, command, option, lengths):
    """A 600 px DEM (diagonal 849 px) at the default --memory-limit: a halo reaching across
    most of the raster (480 px) or past it computes one window reading the raster once (it
    was refused, or cut into windows of 16-32 px that each read all of it); 10^6 px gives
    what 850 px gives; the one window equals windows of 128 px."""
    dem = write_dem(tmp_path / "dem.tif", fractal_terrain(600, 600, seed=5, relief=400.0),
                    nodata=-9999.0, units="m")
    tiled = tmp_path / "tiled.tif"
    *procs, proc = invoke_all(
        *([*command[:1], dem, tmp_path / f"o{length}.tif", *command[1:], option, length,
           "--jobs", "2", "--dtype", "float32"] for length in lengths),
        [*command[:1], dem, tiled, *command[1:], option, lengths[0], "--block-size", "128",
         "--memory-limit", "1GB", "--dtype", "float32"])
    outs = {}
    for length, one in zip(lengths, procs):
        assert one.returncode == 0, one.stderr
        assert "windows of 1024 px" in one.stderr, one.stderr  # one window: the raster
        outs[length] = read_band(tmp_path / f"o{length}.tif")
    assert np.array_equal(outs[lengths[1]], outs[lengths[2]])
    assert proc.returncode == 0, proc.stderr
    assert np.array_equal(outs[lengths[0]], read_band(tiled))


def test_windows_shrink_to_fit_the_memory_limit(tmp_path):
    dem = write_dem(tmp_path / "dem.tif", fractal_terrain(700, 650, seed=4, relief=200.0))
    reference, small = tmp_path / "ref.tif", tmp_path / "small.tif"
    relief = ["relief", dem, "--method", "spline", "--shadows", "--shadow-length", "60px",
              "--light", "300,20"]
    done, proc = obscurance_all([*relief[:2], reference, *relief[2:]],
                                [*relief[:2], small, *relief[2:], "--memory-limit", "24MB",
                                 "--jobs", "2"])
    assert done.returncode == 0, done.stderr
    assert proc.returncode == 0, proc.stderr
    shrunk = re.search(r"windows of (\d+) px", proc.stderr)
    assert shrunk and int(shrunk.group(1)) < 512, proc.stderr  # below the output's block
    assert np.array_equal(read_band(reference), read_band(small))


def test_a_window_that_cannot_fit_names_what_to_lower(tmp_path):
    dem = write_dem(tmp_path / "dem.tif", fractal_terrain(1000, 900, seed=4, relief=200.0))
    shadows, horizon = obscurance_all(
        ["relief", dem, tmp_path / "o.tif", "--shadows", "--shadow-length", "100km",
         "--memory-limit", "16MB"],
        ["run", dem, tmp_path / "o.tif", "--method", "horizon", "--radius", "50km",
         "--memory-limit", "16MB"])
    assert_one_line_error(shadows, 2, "--shadow-length", "--memory-limit")
    assert_one_line_error(horizon, 2, "--radius", "--memory-limit")
    assert not (tmp_path / "o.tif").exists()


def test_the_windows_chosen_fit_the_budget_and_read_no_more_than_the_raster():
    """For any halo, the windows fit the budget, and a halo past the raster reads the raster."""
    from rasterio.windows import Window

    from obscurance.engine.tiling import clamped_read_window, fit_windows, window_bytes

    rng = np.random.default_rng(7)
    for _ in range(300):
        width, height = (int(v) for v in rng.integers(1, 5000, size=2))
        halo = tuple(int(v) for v in rng.choice([0, 3, 40, 700, 10 ** 6, 10 ** 12], size=2))
        lattice = tuple(int(v) for v in rng.choice([1, 1, 8, 32], size=2))
        budget, workers = int(rng.choice([8, 64, 512, 4096])) * 2 ** 20, int(rng.integers(1, 9))
        fitted = fit_windows(budget, 24.0, halo, lattice, width, height, workers)
        if fitted is None:
            assert window_bytes(16, 24.0, halo, lattice, width, height) > budget
            continue
        block, count = fitted
        assert 1 <= count <= workers and block >= 16
        assert window_bytes(block, 24.0, halo, lattice, width, height) * count <= budget
        origin = (int(rng.integers(-10 ** 6, 10 ** 6)), int(rng.integers(-10 ** 6, 10 ** 6)))
        window = Window(0, 0, min(block, width), min(block, height))
        read = clamped_read_window(window, halo, lattice, origin, width, height)
        if halo[0] >= width:
            assert read.width <= width + 2 * (lattice[0] - 1)
        if halo[1] >= height:
            assert read.height <= height + 2 * (lattice[1] - 1)
        assert read.col_off <= 0 and read.row_off <= 0
        assert (read.col_off + origin[1]) % lattice[0] == 0


def test_a_threaded_method_takes_one_window_when_it_reads_less():
    """1000 px raster, halo 133 px, 37 B/px, two workers within the default budget: windows of
    512 px would read 1266² px in all against 1000² for one window. A method that spreads a
    window over the cores itself (the horizon method) takes the one window; a serial one
    keeps two workers (each reads at most 645² px)."""
    from obscurance.engine.tiling import fit_windows

    budget = 96 * 2 ** 20
    assert fit_windows(budget, 37.0, (133, 133), (1, 1), 1000, 1000, 2, threaded=True) \
        == (1024, 1)
    assert fit_windows(budget, 37.0, (133, 133), (1, 1), 1000, 1000, 2) == (512, 2)


@pytest.mark.parametrize("args", [
    ["run"], ["run", "--method", "multiscale"], ["run", "--piece-size", "40px"],
    ["run", "--method", "horizon", "--radius", "45", "--directions", "8"],
    ["relief", "--shadows", "--shadow-length", "1km", "--light", "300,15"],
], ids=lambda a: " ".join(a))
def test_a_halo_clamped_to_the_raster_gives_what_the_full_halo_gives(tmp_path, args):
    """On a raster smaller than the halo, the CLI's output (windows of 16 px and one window)
    equals the method computed on the whole raster padded with nodata by its full halo."""
    from obscurance.api import WriteOptions, plan_file
    from obscurance.io.reading import DemReader
    from obscurance.params import MethodOptions, ReliefOptions
    from obscurance.engine.tiling import crop_slices, global_origin, read_window
    from rasterio.windows import Window

    dem = write_dem(tmp_path / "t.tif", fractal_terrain(30, 41, seed=2, relief=60.0),
                    nodata=-9999.0)
    outs = []
    extras = ([], ["--block-size", "16"])
    procs = invoke_all(*([args[0], dem, tmp_path / f"o{len(extra)}.tif", "--dtype",
                              "float32", *args[1:], *extra] for extra in extras))
    for extra, proc in zip(extras, procs):
        assert proc.returncode == 0, proc.stderr
        outs.append(read_band(tmp_path / f"o{len(extra)}.tif"))
    method_opts = {"--method": "method", "--piece-size": "piece_size", "--radius": "radius",
                   "--directions": "directions"}
    relief_opts = {"--shadow-length": "shadow_length", "--light": "lights"}
    given = dict(zip(args[1::2], args[2::2])) if args[0] == "run" else {}
    if args[0] == "relief":
        given = dict(zip(args[2::2], args[3::2]))
    method = MethodOptions(**{method_opts[k]: (int(v) if k == "--directions" else v)
                              for k, v in given.items() if k in method_opts})
    relief = None
    if args[0] == "relief":
        relief = ReliefOptions(shadows=True, **{relief_opts[k]: ((v,) if k == "--light" else v)
                                                 for k, v in given.items() if k in relief_opts})
    plan, _ = plan_file(str(dem), str(tmp_path / "unused.tif"), method, WriteOptions(), relief)
    m = plan.method
    assert max(m.halo()) >= 30  # the halo reaches past the raster
    whole = Window(0, 0, 41, 30)
    source = read_window(whole, m.halo(), m.lattice(), global_origin(plan.dem.transform))
    with DemReader(plan.dem) as reader:
        z, valid = reader.read(source)
    origin = global_origin(plan.dem.transform)
    lattice_origin = (origin[0] + int(source.row_off), origin[1] + int(source.col_off))
    w = m.compute(z, valid, source, lattice_origin, crop_slices(whole, source))
    expected = np.where(np.isnan(w), -9999.0, w).astype(np.float32)
    for out in outs:
        np.testing.assert_array_equal(out, expected)
