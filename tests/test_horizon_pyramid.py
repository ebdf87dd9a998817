"""The horizon method's fast far field (algorithm="pyramid") against the exact march, and
bit-identical windows through the arrays, the file pipeline and `batch`."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rasterio
from click.testing import CliRunner
from rasterio.windows import Window

from obscurance.cli import main
from obscurance.methods.horizon import horizon_halo_px, horizon_obscurance

from conftest import SHARED_DEMS, fractal_terrain, read, write_dem


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_windows_with_global_origin_equal_the_whole():
    """Radius 70 px: the pyramid's levels 1..3 are used; windows (with odd sizes and a
    negative global origin) reproduce the whole array bit for bit."""
    rows, cols = 190, 173
    rng = np.random.default_rng(3)
    z = fractal_terrain(rows, cols, seed=9, relief=80.0)
    valid = rng.random((rows, cols)) > 0.02
    dx = np.linspace(1.0, 1.2, rows)
    origin = (-517, 3001)
    radius, ndir, k = 70.0, 12, 1 / 32
    full = horizon_obscurance(z, valid, dx, 1.0, 1.0, radius, ndir, k, origin=origin)
    hx, hy = horizon_halo_px(radius, float(dx.min()), 1.0)
    assert hx > 71  # the pyramid's margin
    tiled = np.full_like(full, -1.0)
    for r0 in range(0, rows, 61):
        for c0 in range(0, cols, 47):
            r1, c1 = min(rows, r0 + 61), min(cols, c0 + 47)
            R0, R1 = max(0, r0 - hy), min(rows, r1 + hy)
            C0, C1 = max(0, c0 - hx), min(cols, c1 + hx)
            crop = (slice(r0 - R0, r1 - R0), slice(c0 - C0, c1 - C0))
            tiled[r0:r1, c0:c1] = horizon_obscurance(
                z[R0:R1, C0:C1], valid[R0:R1, C0:C1], dx[R0:R1], 1.0, 1.0, radius, ndir, k,
                crop=crop, origin=(origin[0] + R0, origin[1] + C0), threads=2)
    assert np.array_equal(full, tiled, equal_nan=True)


def test_crop_is_the_crop_of_the_whole():
    z = fractal_terrain(80, 90, seed=2)
    valid = np.ones(z.shape, bool)
    dx = np.ones(80)
    for algorithm in ("exact", "pyramid"):
        full = horizon_obscurance(z, valid, dx, 1.0, 1.0, 40.0, 8, 0.05, algorithm=algorithm)
        part = horizon_obscurance(z, valid, dx, 1.0, 1.0, 40.0, 8, 0.05, algorithm=algorithm,
                                  crop=(slice(7, 61), slice(30, 90)))
        assert np.array_equal(part, full[7:61, 30:90], equal_nan=True)
        assert horizon_obscurance(z, valid, dx, 1.0, 1.0, 40.0, 8, 0.05,
                                  crop=(slice(5, 5), slice(0, 9))).shape == (0, 9)


def test_cost_grows_slowly_with_radius():
    """Sample counts (the work per pixel and direction) with the defaults (24 exact samples,
    12 per octave beyond): logarithmic beyond the near field, under 2x for 8x the radius."""
    from obscurance.methods._horizon_kernels import sample_steps
    from obscurance.methods.horizon import DEFAULT_NEAR_PX, DEFAULT_PER_OCTAVE

    assert (DEFAULT_NEAR_PX, DEFAULT_PER_OCTAVE) == (24, 12)  # levels from 1: near / 2 each
    counts = {r: sample_steps(r, 24, 0)[0].shape[0] for r in (96, 768, 8000)}
    assert counts[96] <= 48 and counts[768] <= 2 * counts[96] and counts[8000] <= 125
    steps, levels = sample_steps(800, 16, 1)
    assert (np.diff(steps) > 0).all() and steps[-1] <= 800 and (np.diff(levels) >= 0).all()
    assert list(steps[:16]) == list(range(1, 17))
    assert sample_steps(50, 0, 0)[0].shape[0] == 50  # the exact march


def _dem(name, window=None):
    with rasterio.open(SHARED_DEMS / name) as src:
        z = src.read(1, window=window).astype(np.float64)
        nodata = src.nodata
    valid = np.isfinite(z) if nodata is None else (z != nodata)
    return z, valid


@pytest.mark.skipif(not SHARED_DEMS.exists(), reason="shared DEMs not available")
@pytest.mark.parametrize("name, dx, dy, z_to_m, window", [
    ("slo_ptuj_lidar1m_1000.tif", 1.0, 1.0, 1.0, Window(350, 250, 260, 240)),
    ("sf_south_usgs24k_ft_converted.tif", 30.0, 30.0, 0.3048, Window(60, 80, 220, 260)),
    ("N44W072.hgt", 66.3, 92.6, 1.0, Window(500, 400, 230, 250)),
    ("akl_tiles/DEM_BA32_4003_2013.tif", 1.0, 1.0, 1.0, Window(100, 200, 250, 250)),
])
@pytest.mark.parametrize("radius_factor", [1, 10])
def test_pyramid_matches_the_exact_march_on_real_dems(name, dx, dy, z_to_m, window,
                                                      radius_factor):
    """Issues 10 and 22's accuracy: mean |dW| <= 0.003 and r >= 0.995 at the default radius
    (3 S, S a 32 px piece) and at 10 times it (30 S), default decay (1 / piece)."""
    z, valid = _dem(name, window)
    piece = 32 * math.sqrt(dx * dy)
    args = (z, valid, np.full(z.shape[0], dx), dy, z_to_m, 3 * piece * radius_factor, 16,
            1 / piece)
    exact = horizon_obscurance(*args, algorithm="exact")
    fast = horizon_obscurance(*args)
    ok = np.isfinite(exact)
    assert np.array_equal(ok, np.isfinite(fast)) and ok.mean() > 0.5
    assert np.mean(np.abs(fast[ok] - exact[ok])) <= 0.003
    assert np.corrcoef(fast[ok], exact[ok])[0, 1] >= 0.995


def test_pipeline_tiles_and_jobs_are_bit_identical(tmp_path):
    dem = write_dem(tmp_path / "dem.tif", fractal_terrain(211, 187, seed=4), units="m")
    outputs = []
    for i, (block, jobs) in enumerate([(None, 1), (53, 2), (100, 1), (64, 2)]):
        out = tmp_path / f"h{i}.tif"
        args = ["run", dem, out, "--method", "horizon", "--radius", "70px", "--directions",
                "8", "--dtype", "float32", "-q", "-j", jobs]
        if block:
            args += ["--block-size", block]
        result = invoke(*args)
        assert result.exit_code == 0, result.output
        outputs.append(read(out)[0])
    for got in outputs[1:]:
        assert np.array_equal(got, outputs[0])
    ref = tmp_path / "exact.tif"
    result = invoke("run", dem, ref, "--method", "horizon", "--radius", "70px",
                    "--directions", "8", "--dtype", "float32", "-q",
                    "--horizon-algorithm", "exact")
    assert result.exit_code == 0, result.output
    exact, profile = read(ref)
    assert profile["tags"]["OBSCURANCE_HORIZON_ALGORITHM"] == "exact"
    assert np.mean(np.abs(exact - outputs[0])) < 0.003
    bad = invoke("run", dem, tmp_path / "x.tif", "--horizon-algorithm", "exact")
    assert bad.exit_code != 0 and "--method horizon" in bad.output


def test_batch_tiles_equal_run_on_the_mosaic(tmp_path):
    from test_batch import TILES, assert_outputs_match, merged_run

    opts = ["--method", "horizon", "--radius", "40px", "--directions", "8", "--dtype",
            "float32", "-q"]
    out = tmp_path / "out"
    result = invoke("batch", TILES, "--out-dir", out, "--jobs", "2", *opts)
    assert result.exit_code == 0, result.output
    reference, transform = merged_run(sorted(TILES.glob("*.tif")), tmp_path, *opts)
    assert_outputs_match(out, reference, transform, 4)
